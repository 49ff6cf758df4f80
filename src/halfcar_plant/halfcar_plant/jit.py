"""The one decorator of the compiled kernels: numba's ``njit`` with an on-disk cache.

Every kernel of the core is a plain Python function on floats and float64
arrays, decorated with `kernel`.  With numba importable it is compiled on its
first call (and the machine code cached next to the source, or under
``NUMBA_CACHE_DIR``); with ``NUMBA_DISABLE_JIT=1`` numba hands back the Python
function itself, and without numba the decorator does the same: one source of
the equations, compiled or not (docs/kernels.md).

Degradation is loud once and never fatal: no numba, or no writable cache
location, each gives one `RuntimeWarning` and the code runs (uncompiled, or
compiled without the disk cache).

The cache lives in a directory named after a hash of every kernel-bearing
source file (`cache_dir`): numba keys a cache entry on the mtime of its own
file only, so `run_block` (graph.py) would otherwise load stale machine code
after a change to a controller kernel it calls (seen: MFAFLC's new law ran
with the old one's layout).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import os
import sys
import warnings
from pathlib import Path

try:
    import numba
    from numba.core import cpu as _numba_cpu, options as _numba_options
    from numba.np import linalg as _numba_linalg
except ImportError:  # pragma: no cover - exercised by a subprocess test
    numba = None

__all__ = ['kernel', 'COMPILED', 'status']

_warned: set = set()

COMPILED = numba is not None and os.environ.get('NUMBA_DISABLE_JIT', '0') in ('', '0')
"""True when kernels are compiled (numba importable and not disabled)."""

KERNEL_PACKAGES = ('halfcar_plant', 'road_profile', 'halfcar_controller', 'halfcar_bringup')


def kernel_fingerprint(packages=KERNEL_PACKAGES) -> str:
    """Hash of the source of every module of `packages` (and their subpackages: the graph's
    loop in ``run/`` calls the metrics' pass in ``metrics/``) that defines a kernel."""
    h = hashlib.sha256()
    for pkg in packages:
        spec = importlib.util.find_spec(pkg)
        for where in (spec.submodule_search_locations or []) if spec else []:
            for f in sorted(Path(where).rglob('*.py')):
                text = f.read_bytes()
                if b'@kernel' in text:
                    name = f.relative_to(where).as_posix()
                    h.update(f'{pkg}/{name}'.encode() + b'\0' + text)
    return h.hexdigest()[:16]


def cache_dir() -> str:
    """Where the compiled kernels are cached: ``$NUMBA_CACHE_DIR`` (default
    ``${XDG_CACHE_HOME:-~/.cache}/halfcar``) / ``kernels-<fingerprint>``."""
    base = os.environ.get('NUMBA_CACHE_DIR') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache'),
        'halfcar')
    return os.path.join(base, 'kernels-' + kernel_fingerprint())


def defer_blas_check() -> None:
    """Answer numba's start-up BLAS check by whether scipy is installed, without importing it.

    ``numba.np.arraymath``, imported when the first kernel is loaded, sets ``_HAVE_BLAS``
    by importing ``scipy.linalg`` (0.13-0.28 s of every command's start on this VM, measured
    2026-12-21, though no kernel of ours calls BLAS).  Here that module is imported with
    numba's ``ensure_blas`` answering from ``find_spec('scipy')``, and numba's own check is
    put back at once: a kernel that types a BLAS call (``np.dot`` ...) still runs it in full
    (its import and its LAPACK integer-width guard).  Not a public hook of numba, so
    `tests/test_kernels.py` checks both halves; a numba without these names is left as it is.
    """
    if 'numba.np.arraymath' in sys.modules:
        return
    real = getattr(_numba_linalg, 'ensure_blas', None)
    if real is None:   # pragma: no cover - another numba layout: left as it is
        return

    def scipy_installed():
        if importlib.util.find_spec('scipy') is None:
            raise ImportError('scipy is not installed')

    _numba_linalg.ensure_blas = scipy_installed
    try:   # the import must happen now, inside the patch: hence not a statement at the top
        importlib.import_module('numba.np.arraymath')
    finally:
        _numba_linalg.ensure_blas = real


if COMPILED:
    numba.config.CACHE_DIR = cache_dir()
    defer_blas_check()


def _warn_once(key: str, message: str) -> None:
    if key not in _warned:
        _warned.add(key)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def _uncompiled(func):
    """`func` itself, saying once per process, at the first call of any kernel, that the
    kernels run uncompiled: a process that only defines them (a launch file, a parameter
    writer) says nothing it does not do."""

    @functools.wraps(func)
    def first_call(*args, **kwargs):
        _warn_once('numba', 'halfcar: numba is not importable; the kernels run as plain '
                            'Python (correct, but about 100x slower); a node executable moves '
                            'to a Python with numba by itself when it finds one '
                            '($HALFCAR_NODE_PYTHON, python3 on PATH, the workspace\'s .venv-ros)')
        return func(*args, **kwargs)

    return first_call


def allow_noalias() -> None:
    """Let ``numba.njit(noalias=True)`` through: numba's own flag (its parfors' gufuncs set
    it), which marks every array argument's data ``noalias`` for LLVM; not a public option,
    so `tests/test_lanes.py` checks that the loop across vehicles is still vectorised."""
    if not hasattr(_numba_cpu.CPUTargetOptions, 'noalias'):
        _numba_cpu.CPUTargetOptions.noalias = _numba_options.TargetOptions.Mapping('noalias')


def kernel(func=None, *, nogil: bool = False, reassociate: bool = False, inline: bool = False,
           vector: bool = False, nrt: bool = True):
    """Compile `func` with ``numba.njit(cache=True)``; fall back without losing it.

    ``@kernel(nogil=True)`` for a kernel that runs long (the closed loop, `graph.run_block`;
    the road's and the metrics' passes over a block of a run, 0.1-0.3 ms each in a study):
    its calls release the GIL, so the threads of ``halfcar sweep``'s local cluster run it
    on every core at once. Short kernels keep the GIL: releasing it around a call of
    microseconds makes the thread wait for the GIL again, up to the interpreter's switch
    interval (5 ms), whenever another thread runs Python. The numerics are the same.

    ``@kernel(reassociate=True)`` lets the compiler reorder floating-point additions
    (LLVM's ``reassoc`` flag only: no FMA contraction, NaN and infinity kept): long sums
    become SIMD partial sums.  Only for a kernel whose result is a long sum (the GL
    derivative); it then differs from the uncompiled reference in the last bits.

    ``@kernel(inline=True)``: inlined into its callers by numba (a helper of a loop that
    must vectorise: a call in the loop, or an array passed to one, keeps LLVM from it).
    ``@kernel(vector=True)``: a loop across vehicles (`halfcar_plant.lanes`): its array
    arguments declared not to alias each other (`allow_noalias`) and numpy's error model
    (no test of every division for zero, which is a branch); the same bits.

    ``@kernel(nrt=False)``: a kernel that makes no array (its work arrays are arguments),
    compiled without numba's runtime (its ``_nrt`` flag): an array view it makes, or passes
    to a call, then costs no reference count.  Each count is an atomic add and subtract on
    the parent array's record; the per-step kernels' views (a controller's rows and the
    slices of its state) spent ~12 % of the sweep's CPU in them (perf, 2026-12-21).  An
    array made in such a kernel fails to compile, loudly; the numbers are the same.

    No numba: `func` (pure Python) behind a wrapper that warns, once for the process, at
    the first call.  No writable cache location: compiled without the disk cache (one
    warning).
    """
    if func is None:
        return lambda f: kernel(f, nogil=nogil, reassociate=reassociate, inline=inline,
                                vector=vector, nrt=nrt)
    if numba is None:
        return _uncompiled(func)
    options = dict(nogil=nogil, fastmath={'reassoc'} if reassociate else False)
    if inline:
        options.update(inline='always')
    if vector:
        allow_noalias()
        options.update(noalias=True, error_model='numpy', boundscheck=False)
    if not nrt and hasattr(_numba_cpu.CPUTargetOptions, '_nrt'):
        options.update(_nrt=False)
    try:
        return numba.njit(cache=True, **options)(func)
    except RuntimeError as err:   # numba: "cannot cache function ...: no locator available"
        _warn_once('cache', f'halfcar: the compiled kernels cannot be cached on disk ({err}); '
                            'they are compiled again in every process')
        return numba.njit(cache=False, **options)(func)


def status() -> str:
    """One line: compiled or not, and why (for benchmarks and reports)."""
    if numba is None:
        return 'pure Python (numba not importable)'
    if not COMPILED:
        return f'pure Python (NUMBA_DISABLE_JIT, numba {numba.__version__})'
    return f'compiled (numba {numba.__version__})'
