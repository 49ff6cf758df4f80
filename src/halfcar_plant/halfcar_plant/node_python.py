"""A node executable started on an interpreter without numba moves to one that has it.

colcon writes the interpreter it ran under into every executable's ``#!``; on
a Jazzy whose Python has no numba (the shared Jazzy of these machines) a node
started by ``ros2 run``, by launch or by hand would run its kernels as plain
Python, about 100 times slower.  Before any kernel is defined (this runs from
``halfcar_plant/__init__``), an installed node executable (``lib/<pkg>/*_node``,
``halfcar_composed``) whose interpreter lacks numba re-executes itself, as
``ros2 run --prefix PYTHON`` would, on the first of: ``$HALFCAR_NODE_PYTHON``,
the ``python3`` first on PATH, the workspace's ``.venv-ros`` (the README's),
that is a venv of this Python version with numba.  With none, the kernels'
one warning says so, at their first call.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

PACKAGES = ('halfcar_plant', 'road_profile', 'halfcar_controller', 'halfcar_bringup')
"""The packages whose ``lib/<pkg>`` executables are nodes."""

CHECKED = 'HALFCAR_NODE_PYTHON_CHECKED'
"""Set in the environment of the re-executed process: it never moves again."""

def is_node_executable(argv0: str) -> bool:
    """True for an installed node executable: ``.../lib/<pkg>/NAME_node`` or halfcar_composed."""
    path = Path(argv0)
    return (path.parent.name in PACKAGES and path.parent.parent.name == 'lib'
            and (path.name.endswith('_node') or path.name == 'halfcar_composed'))


def candidates(argv0: str) -> list[str]:
    """Interpreters to try, in order (the workspace is four levels above lib/<pkg>/exe)."""
    out = [os.environ.get('HALFCAR_NODE_PYTHON', ''), shutil.which('python3') or '']
    parents = Path(argv0).resolve().parents
    if len(parents) > 4:
        out.append(str(parents[4] / '.venv-ros' / 'bin' / 'python3'))
    # A venv's python3 is a link to its base interpreter: compare the paths, not their targets.
    seen, keep = {sys.executable}, []
    for exe in out:
        if exe and os.access(exe, os.X_OK) and exe not in seen:
            seen.add(exe)
            keep.append(exe)
    return keep


def has_numba(exe: str) -> bool:
    """Is `exe` a venv of this interpreter's version with numba installed?  Read from its
    files, not by starting it (a probe costs a second on a busy machine); the venv sees
    rclpy through the same PYTHONPATH as this process."""
    root = Path(exe).parent.parent
    try:
        cfg = (root / 'pyvenv.cfg').read_text()
    except OSError:
        return False
    version = {k.strip(): v.strip() for k, _, v in
               (ln.partition('=') for ln in cfg.splitlines())}.get('version', '')
    want = f'{sys.version_info.major}.{sys.version_info.minor}'
    return ((version == want or version.startswith(want + '.'))
            and any(root.glob(f'lib/python{want}/site-packages/numba/__init__.py')))


def move_to_numba() -> None:
    """Re-execute this node executable on an interpreter with numba, if it needs one."""
    argv0 = sys.argv[0] if sys.argv else ''
    if (os.environ.get(CHECKED) or not is_node_executable(argv0)
            or importlib.util.find_spec('numba') is not None):
        return
    for exe in candidates(argv0):
        if has_numba(exe):
            os.execve(exe, [exe, argv0, *sys.argv[1:]], {**os.environ, CHECKED: exe})
    os.environ[CHECKED] = 'none'
