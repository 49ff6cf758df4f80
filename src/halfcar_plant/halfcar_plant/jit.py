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
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import warnings
from pathlib import Path

try:
    import numba
except ImportError:  # pragma: no cover - exercised by a subprocess test
    numba = None

__all__ = ['kernel', 'COMPILED', 'status']

_warned: set = set()

COMPILED = numba is not None and os.environ.get('NUMBA_DISABLE_JIT', '0') in ('', '0')
"""True when kernels are compiled (numba importable and not disabled)."""


def _warn_once(key: str, message: str) -> None:
    if key not in _warned:
        _warned.add(key)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


_PACKAGES = ('halfcar_plant', 'halfcar_controller', 'road_profile', 'halfcar_bringup')


def _drop_stale_caches() -> None:
    """Drop the packages' cached kernels when any of their sources changed.

    numba keys a kernel's disk cache on the kernel's own file only: a kernel
    that calls a kernel of another file (``run_block`` -> ``mfaflc_step`` ->
    ``gl_push``) would load machine code built from the old callee.  One stamp
    (path, mtime, size of every module of the four packages) is kept beside this
    module; when it differs, every ``*.nbi``/``*.nbc`` in the packages'
    ``__pycache__`` goes and the next call compiles.  Best effort: an unwritable
    tree is left as it is.
    """
    try:
        dirs = []
        for name in _PACKAGES:
            spec = importlib.util.find_spec(name)
            if spec is not None and spec.submodule_search_locations:
                dirs += [Path(d) for d in spec.submodule_search_locations]
        digest = hashlib.sha1()
        for d in sorted(dirs):
            for f in sorted(d.glob('*.py')):
                st = f.stat()
                digest.update(f'{f}:{st.st_mtime_ns}:{st.st_size}\n'.encode())
        mark = Path(__file__).parent / '__pycache__' / 'halfcar-kernels.stamp'
        if mark.is_file() and mark.read_text() == digest.hexdigest():
            return
        for d in dirs:
            for f in (d / '__pycache__').glob('*.nb[ic]'):
                f.unlink(missing_ok=True)
        mark.parent.mkdir(exist_ok=True)
        mark.write_text(digest.hexdigest())
    except OSError:
        pass


if COMPILED:
    _drop_stale_caches()


def kernel(func):
    """Compile `func` with ``numba.njit(cache=True)``; fall back without losing it.

    No numba: `func` itself (pure Python, one warning for the process).  No
    writable cache location: compiled without the disk cache (one warning).
    """
    if numba is None:
        _warn_once('numba', 'halfcar: numba is not importable; the kernels run as plain '
                            'Python (correct, but about 100x slower)')
        return func
    try:
        return numba.njit(cache=True)(func)
    except RuntimeError as err:   # numba: "cannot cache function ...: no locator available"
        _warn_once('cache', f'halfcar: the compiled kernels cannot be cached on disk ({err}); '
                            'they are compiled again in every process')
        return numba.njit(cache=False)(func)


def status() -> str:
    """One line: compiled or not, and why (for benchmarks and reports)."""
    if numba is None:
        return 'pure Python (numba not importable)'
    if not COMPILED:
        return f'pure Python (NUMBA_DISABLE_JIT, numba {numba.__version__})'
    return f'compiled (numba {numba.__version__})'
