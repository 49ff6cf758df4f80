"""An older commit of this repository, checked out beside it, run with this interpreter.

`worktree(rev)` checks `rev` out in a temporary git worktree (removed on exit);
`env_for(tree)` is this interpreter's environment with that tree's packages
first on PYTHONPATH (ahead of the editable installs of the current tree) and
its own numba cache.  bench_runpath.py and same_outputs.py compare the
current tree against an older one this way, in the same run.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEFORE_REDESIGN = '5caff72'
"""The last commit before issue 16's redesign of the run path."""
PACKAGES = ('road_profile', 'halfcar_plant', 'halfcar_controller', 'halfcar_bags',
            'halfcar_bringup')


@contextlib.contextmanager
def worktree(rev: str):
    """`rev` checked out in a temporary directory (its path); removed afterwards."""
    with tempfile.TemporaryDirectory(prefix='halfcar_old_') as tmp:
        tree = Path(tmp) / 'tree'
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', '-q', str(tree),
                        rev], check=True)
        try:
            yield tree
        finally:
            subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force', str(tree)],
                           check=False)


def user_env(**extra: str) -> dict[str, str]:
    """This interpreter's environment as a user's command has it: Python writes and reads its
    bytecode caches (``PYTHONDONTWRITEBYTECODE`` dropped).  With the variable set, a checkout
    with no ``__pycache__`` (the older commit's fresh worktree) compiles every module of every
    command, ~0.2 s of its start-up that this tree's cached modules do not pay: a bias in the
    ratio (measured 2026-12-21)."""
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONDONTWRITEBYTECODE'}
    env.update(extra)
    return env


def env_for(tree: Path) -> dict[str, str]:
    """`user_env` with the packages of `tree` first on the path and its own kernel cache."""
    paths = [str(tree / 'src' / p) for p in PACKAGES if (tree / 'src' / p).is_dir()]
    return user_env(PYTHONPATH=os.pathsep.join(paths), NUMBA_CACHE_DIR=str(tree / '.numba-cache'))


HALFCAR = [sys.executable, '-m', 'halfcar_bringup.cli']
"""The ``halfcar`` command of whichever tree `env_for` puts first (both trees have it)."""
