"""Issue 21, files and disk: --force replaces only a bag, recover never deletes its source,
non-UTF-8 paths are refused before anything runs, a full disk is exit status 1, no lock file
is left behind, a quoted number is a string (as rcl_yaml_param_parser reads it).

Every case calls the CLI in process (fast); the tmpfs case mounts a real 2 MiB file system.
"""

import errno
import os
import subprocess
from pathlib import Path

import pytest

from halfcar_bags import target as target_mod
from halfcar_bags.target import BagLockedError, BagTarget, lock_path
from halfcar_bags.writer import BagRecorder
from halfcar_plant.parameters import parse_value
from test_cli_errors import RUN, halfcar, one_error

def precious(folder: Path) -> Path:
    (folder / 'deep').mkdir(parents=True)
    thesis = folder / 'deep' / 'thesis.tex'
    thesis.write_text('precious\n')
    return thesis


def a_bag(capsys, out: Path) -> Path:
    status, _, err = halfcar(capsys, *RUN, '--out', out)
    assert status == 0, err
    return out / 'pid_bump'


# -- items 1 and 2: --force replaces a bag, nothing else ------------------------------------------

def test_recover_force_refuses_a_folder_that_is_not_a_bag(tmp_path, capsys):
    src = a_bag(capsys, tmp_path / 'src9')
    arb = tmp_path / 'arb'
    thesis = precious(arb)
    status, _, err = halfcar(capsys, 'recover', src, '--out', arb, '--force')
    line = one_error(err)
    assert status == 2
    assert str(arb) in line and 'not a bag' in line and 'deep' in line, line
    assert thesis.read_text() == 'precious\n'
    assert sorted(p.name for p in arb.iterdir()) == ['deep']


def test_recover_never_deletes_its_source(tmp_path, capsys):
    mybags = tmp_path / 'mybags'
    src = a_bag(capsys, mybags)
    other = mybags / 'other'
    other.mkdir()
    (other / 'keep.txt').write_text('x')
    before = sorted(p.name for p in src.iterdir())
    status, _, err = halfcar(capsys, 'recover', src, '--out', mybags, '--force')
    line = one_error(err)
    assert status == 2 and 'source' in line, line
    assert sorted(p.name for p in src.iterdir()) == before
    assert (other / 'keep.txt').read_text() == 'x'
    status, _, err = halfcar(capsys, 'recover', src, '--out', src / 'inner', '--force')
    assert status == 2 and 'source' in one_error(err)
    assert sorted(p.name for p in src.iterdir()) == before


@pytest.mark.parametrize('command', ['run', 'replay', 'compare'])
def test_force_does_not_delete_what_is_not_a_bag(tmp_path, capsys, command):
    out = tmp_path / 'out7'
    if command == 'run':
        argv, name = [*RUN, '--out', out], 'pid_bump'
    elif command == 'replay':
        src = a_bag(capsys, tmp_path / 'src')
        argv, name = ['replay', src, '--controller', 'pid', '--quiet', '--out', out], \
            'pid_bump_replay_pid'
    else:
        argv, name = ['compare', '--controllers', 'pid', '--roads', 'bump', '--no-figures',
                      '--jobs', '1', '--out', out], 'pid_bump'
    thesis = precious(out / name)
    for force in ([], ['--force']):
        status, _, err = halfcar(capsys, *argv, *force)
        line = one_error(err)
        assert status == 2, err
        assert 'not a bag' in line and 'deep' in line and 'a bag exists' not in line, line
        assert thesis.read_text() == 'precious\n'


def test_force_refuses_a_bag_with_a_file_of_the_user(tmp_path, capsys):
    bag = a_bag(capsys, tmp_path)
    (bag / 'notes.txt').write_text('mine')
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path, '--force')
    line = one_error(err)
    assert status == 2 and 'notes.txt' in line, line
    assert (bag / 'notes.txt').read_text() == 'mine'


def test_force_refuses_an_mcap_the_metadata_does_not_list(tmp_path, capsys):
    bag = a_bag(capsys, tmp_path)
    (bag / 'mine.mcap').write_bytes(b'user data')
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path, '--force')
    assert status == 2 and 'mine.mcap' in one_error(err)
    assert (bag / 'mine.mcap').read_bytes() == b'user data'


def test_force_replaces_a_bag_of_ours_and_leaves_nothing_beside_it(tmp_path, capsys):
    bag = a_bag(capsys, tmp_path)
    first = (bag / 'metadata.yaml').read_text()
    status, _, err = halfcar(capsys, *RUN[:-2], '0.07', '--quiet', '--out', tmp_path, '--force')
    assert status == 0, err
    assert (bag / 'metadata.yaml').read_text() != first
    assert sorted(p.name for p in bag.iterdir()) == ['foxglove_layout.json', 'metadata.yaml',
                                                     'pid_bump_0.mcap']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['pid_bump']  # no .lock, no .old


def test_without_force_the_refusal_says_a_bag_is_there(tmp_path, capsys):
    a_bag(capsys, tmp_path)
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path)
    assert status == 2 and 'a bag exists there: pass --force' in one_error(err)


# -- the lock file --------------------------------------------------------------------------------

def test_no_lock_file_is_left_after_a_run(tmp_path, capsys):
    a_bag(capsys, tmp_path)
    assert not lock_path(tmp_path / 'pid_bump').exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['pid_bump']


def test_a_second_writer_is_refused_and_the_lock_goes_with_the_first(tmp_path):
    first = BagTarget(tmp_path / 'x')
    first.acquire()
    with pytest.raises(BagLockedError):
        BagTarget(tmp_path / 'x').acquire()
    first.discard()
    assert not lock_path(tmp_path / 'x').exists()
    assert list(tmp_path.iterdir()) == []


def test_a_lock_taken_on_a_removed_lock_file_is_taken_again(tmp_path, monkeypatch):
    """The race of removing a lock file: B opens it, A removes it and lets go, B locks the
    removed file. B must notice and lock the file at the path, so that C is refused."""
    first = BagTarget(tmp_path / 'x')
    first.acquire()
    real_open = target_mod.open_lock_file
    calls = []

    def open_then_first_lets_go(path):
        fd = real_open(path)
        calls.append(path)
        if len(calls) == 1:
            first.discard()  # removes the lock file B has just opened
        return fd

    monkeypatch.setattr(target_mod, 'open_lock_file', open_then_first_lets_go)
    second = BagTarget(tmp_path / 'x')
    second.acquire()
    monkeypatch.setattr(target_mod, 'open_lock_file', real_open)
    assert len(calls) == 2
    assert os.fstat(second._lock_fd).st_ino == os.stat(lock_path(tmp_path / 'x')).st_ino
    with pytest.raises(BagLockedError):
        BagTarget(tmp_path / 'x').acquire()
    second.discard()


# -- item 12: a full disk is a failed run, status 1 ----------------------------------------------

def test_a_full_disk_is_status_1_and_the_old_bag_survives(tmp_path, capsys, monkeypatch):
    bag = a_bag(capsys, tmp_path)
    old = {p.name: p.read_bytes() for p in bag.iterdir()}

    def full(self, bag_file, rows):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(BagRecorder, '_write_steps', full)
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path, '--force')
    line = one_error(err)
    assert status == 1, err
    assert 'No space left on device' in line, line
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ['pid_bump']


def test_a_killed_runs_partial_with_this_pid_is_kept(tmp_path):
    """PIDs come round again: the partial bag of a killed run that had this PID is recover's,
    not ours to delete."""
    killed = tmp_path / f'.x.partial-{os.getpid()}'
    killed.mkdir()
    (killed / 'x_0.mcap').write_bytes(b'the killed run\'s samples')
    new = BagTarget(tmp_path / 'x')
    tmp = new.acquire()
    assert tmp != killed
    new.discard()
    assert (killed / 'x_0.mcap').read_bytes() == b'the killed run\'s samples'


@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / 'disk'
    mnt.mkdir()
    try:
        done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mnt)],
                              capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired) as err:
        pytest.skip(f'cannot mount a tmpfs here: {err}')
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
    try:
        yield mnt
    finally:
        subprocess.run(['umount', '-l', str(mnt)], capture_output=True, timeout=20)


def test_a_real_full_disk_is_status_1(small_disk, capsys):
    status, _, err = halfcar(capsys, *RUN[:-2], '1', '--quiet', '--out', small_disk)
    assert status == 0, err
    bag = small_disk / 'pid_bump'  # about 430 kB
    old = {p.name: p.read_bytes() for p in bag.iterdir()}
    status, _, err = halfcar(capsys, 'run', '--controller', 'pid', '--road', 'bump',
                             '--duration', '20', '--quiet', '--out', small_disk, '--force')
    line = one_error(err)
    assert status == 1, err
    assert 'No space left on device' in line, line
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == old
    assert sorted(p.name for p in small_disk.iterdir()) == ['pid_bump']
    copies = 0
    while True:  # recover until the disk is full: one line naming the bag, status 1
        copies += 1
        assert copies < 20, 'the 2 MiB disk never filled'
        out = small_disk / f'r{copies}'
        status, _, err = halfcar(capsys, 'recover', bag, '--out', out)
        if status:
            break
    line = one_error(err)
    assert status == 1 and str(out) in line and 'No space left on device' in line, line
    assert not out.exists() and {p.name: p.read_bytes() for p in bag.iterdir()} == old
    assert not [p for p in small_disk.iterdir() if p.name.startswith('.')]


def test_rewriting_results_on_a_full_disk_leaves_no_tmp(tmp_path, monkeypatch):
    from halfcar_bringup.studies import sweep

    results = sweep.ResultsFile.__new__(sweep.ResultsFile)
    results.path = tmp_path / 'results.csv'
    results.path.write_text('a,status\n1,ok\n')
    results.header = ['a', 'status']
    results.done = {('1',): {'a': '1', 'status': 'ok'}}
    results._lines = {}
    real_replace = os.replace

    def full(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(sweep.os, 'replace', full)
    with pytest.raises(OSError):
        results.rewrite_in_order([('1',)])
    monkeypatch.setattr(sweep.os, 'replace', real_replace)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['results.csv']
    assert results.path.read_text() == 'a,status\n1,ok\n'


# -- item 11: a path that is not UTF-8 is refused before anything runs ---------------------------

BAD = os.fsdecode(b'swbad\xff')


@pytest.mark.parametrize('argv', [
    ['sweep', '--controllers', 'pid', '--road', 'bump', '--duration', '0.05', '--no-figures',
     '--quiet', '--out', BAD],
    ['compare', '--controllers', 'pid', '--roads', 'bump', '--no-figures', '--out', BAD],
    [*RUN, '--out', BAD],
    [*RUN, '--params', os.fsdecode(b'p\xff.yaml')],
])
def test_a_path_that_is_not_utf8_is_refused_first(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    (tmp_path / os.fsdecode(b'p\xff.yaml')).write_text('plant_node: {ros__parameters: {}}\n')
    status, _, err = halfcar(capsys, *argv)
    line = one_error(err)
    assert status == 2, err
    assert 'UTF-8' in line and '\\xff' in line, line
    assert '--out' in line or '--params' in line, line
    assert sorted(os.listdir(tmp_path)) == [os.fsdecode(b'p\xff.yaml')]


# -- a quoted number is a string, as ROS 2 reads a parameter file -------------------------------

def test_a_quoted_number_is_a_string():
    assert parse_value('"500"') == '500'
    assert parse_value("'500'") == '500'
    assert parse_value('"nan"') == 'nan'
    assert parse_value('500') == 500
    assert parse_value('0x1F4') == 500  # rcl: strtol(value, &end, 0), an integer
    nan = parse_value('nan')
    assert isinstance(nan, float) and nan != nan  # rcl: strtod reads nan


def test_a_quoted_number_is_refused_for_a_float_parameter(capsys, tmp_path):
    status, _, err = halfcar(capsys, *RUN, '--no-bag', '--set', 'plant_node.sprung_mass="500"')
    line = one_error(err)
    assert status == 2 and 'sprung_mass' in line and 'a finite number' in line, line


def test_a_layout_that_does_not_fit_leaves_no_half_file(small_disk):
    """The layout is written after the bag is in place: on a full disk it is not left half
    written (nor a temporary file that would make the bag one --force refuses)."""
    from halfcar_bringup.report import foxglove

    bag = small_disk / 'b'
    bag.mkdir()
    free = os.statvfs(small_disk)
    (small_disk / 'filler').write_bytes(b'x' * (free.f_bavail * free.f_frsize - 4096))
    with pytest.raises(OSError) as err:
        foxglove.write_layout(bag)
    assert err.value.errno == errno.ENOSPC
    assert list(bag.iterdir()) == []
    (small_disk / 'filler').unlink()
    foxglove.write_layout(bag)
    assert [p.name for p in bag.iterdir()] == ['foxglove_layout.json']


def test_a_file_dropped_into_the_old_bag_during_the_swap_is_kept(tmp_path, capsys,
                                                                 monkeypatch):
    """The old bag's files go by the names checked, its folder by rmdir: a file that
    appears in it after the check (a race with the user) survives, with a warning."""
    bag = a_bag(capsys, tmp_path)
    real_rename = os.rename
    moved = []

    def rename_then_user_writes(src, dst):
        real_rename(src, dst)
        if Path(src) == bag and not moved:
            moved.append(Path(dst))
            (Path(dst) / 'late.txt').write_text('mine')

    rec = BagRecorder(bag, force=True).open()
    monkeypatch.setattr(os, 'rename', rename_then_user_writes)
    with pytest.warns(UserWarning, match='the replaced bag was kept'):
        rec.close()
    monkeypatch.setattr(os, 'rename', real_rename)
    (old,) = moved
    assert [p.name for p in old.iterdir()] == ['late.txt']
    assert (old / 'late.txt').read_text() == 'mine'
    assert (bag / 'metadata.yaml').is_file()
