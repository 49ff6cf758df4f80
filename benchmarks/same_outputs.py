"""Every output of the main commands, byte for byte, against the same commands of an older commit.

    python benchmarks/same_outputs.py [--against REV]

A refactoring that promises "behaviour unchanged" (issue 16) is held to it
here: the older commit is checked out in a temporary worktree, and both trees
run the same commands into the same directory one after the other (a path
is part of a replay's metadata): `halfcar run` of 3 roads x 4 controllers,
one with --seed, --duration and --set, a closed-loop and an open-loop
replay, `halfcar metrics`, `halfcar compare` and a small `halfcar sweep`.
Every file is compared with the other tree's; report.html (its time stamp)
and the commands' own lines (timings, the order runs finish in) are listed
apart.  Exit status 1 when a bag, a metrics file or a result differs.
"""

from __future__ import annotations

import argparse
import filecmp
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from old_commit import BEFORE_REDESIGN, HALFCAR, ROOT, env_for, worktree

ROADS = ('bump', 'sine', 'random')
CONTROLLERS = ('passive', 'pid', 'ipid', 'mfaflc')
APART = ('report.html', '.out')
"""Files expected to differ: report.html carries its time stamp, *.out the commands' timings."""


def commands(out: Path) -> list[tuple[str, list[str]]]:
    """(name of the stdout file, arguments) of every command, writing under `out`."""
    cmds = [(f'run_{c}_{r}.json', ['run', '--controller', c, '--road', r, '--out', f'{out}/bags',
                                   '--quiet', '--json'])
            for r in ROADS for c in CONTROLLERS]
    cmds += [
        ('run_set.json', ['run', '--controller', 'pid', '--road', 'random', '--seed', '3',
                          '--duration', '4', '--set', 'plant_node.sprung_mass=550',
                          '--out', f'{out}/bags2', '--quiet', '--json']),
        ('replay.json', ['replay', f'{out}/bags/passive_random', '--controller', 'mfaflc',
                         '--out', f'{out}/replay', '--quiet', '--json']),
        ('openloop.json', ['replay', f'{out}/bags/mfaflc_sine', '--controller', 'mfaflc',
                           '--open-loop', '--json']),
        ('metrics.json', ['metrics', f'{out}/bags/mfaflc_bump', '--json']),
        ('compare.out', ['compare', '--out', f'{out}/compare', '--no-figures', '--jobs', '1']),
        ('sweep.out', ['sweep', '--controllers', 'pid', 'mfaflc', '--road', 'random', '--grid',
                       'plant_node.sprung_mass=450,550', '--seeds', '1:3', '--duration', '2',
                       '--out', f'{out}/sweep', '--no-figures', '--quiet']),
    ]
    return cmds


def produce(tree: Path, work: Path, keep: Path) -> None:
    """Run every command of `tree` into `work`, then move the outputs to `keep`."""
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    for name, argv in commands(work):
        with open(work / name, 'w') as f:
            r = subprocess.run([*HALFCAR, *argv], env=env_for(tree), cwd=tree, stdout=f,
                               stderr=subprocess.STDOUT)
        if r.returncode != 0:
            sys.exit(f'{tree}: halfcar {" ".join(argv)} exited {r.returncode}')
    shutil.move(str(work), keep)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--against', default=BEFORE_REDESIGN, help='the older commit')
    args = ap.parse_args()
    with worktree(args.against) as old, tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / 'work'
        produce(old, work, Path(tmp) / 'old')
        produce(ROOT, work, Path(tmp) / 'new')
        files = sorted(p.relative_to(Path(tmp) / 'old') for p in (Path(tmp) / 'old').rglob('*')
                       if p.is_file())
        same, apart, differ, gone = 0, [], [], []
        for rel in files:
            a, b = Path(tmp) / 'old' / rel, Path(tmp) / 'new' / rel
            if not b.is_file():
                gone.append(str(rel))
            elif filecmp.cmp(a, b, shallow=False):
                same += 1
            elif rel.name.endswith(APART):
                apart.append(str(rel))
            else:
                differ.append(str(rel))
        missing = sorted({str(p.relative_to(Path(tmp) / 'new'))
                          for p in (Path(tmp) / 'new').rglob('*') if p.is_file()}
                         - {str(r) for r in files})
    print(f'{same} of {len(files)} files byte-identical to {args.against}\'s '
          f'(bags, metadata, layouts, metrics, results)')
    print(f'differ as expected (time stamps, timings, completion order): {", ".join(apart)}')
    if gone or missing:
        print(f'only in the old tree: {", ".join(gone) or "-"}; only in the new tree: '
              f'{", ".join(missing) or "-"}')
    if differ:
        print(f'DIFFER: {", ".join(differ)}')
    return 1 if differ or gone or missing else 0


if __name__ == '__main__':
    sys.exit(main())
