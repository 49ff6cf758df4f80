"""The batched sweep on a multi-process local Dask cluster: a scheduler and two worker
processes on loopback (issue 20's cluster path, bounded: a dozen short runs)."""

from __future__ import annotations

import pytest

from halfcar_bringup.studies import sweep
from halfcar_bringup.studies.study_dir import RESULTS

distributed = pytest.importorskip('distributed')

STUDY = sweep.Study(('pid', 'mfaflc'), 'random',
                    sweep.parse_grid(['plant_node.sprung_mass=450,550']),
                    sweep.parse_seeds('1:3'), 0.2)


def test_the_batched_sweep_on_worker_processes_gives_the_local_rows(tmp_path):
    """Each task (a batch of points) pickled to a worker process and run there: results.csv
    equals the one of this process's threads, byte for byte."""
    local = sweep.run_study(STUDY, tmp_path / 'local', workers=2)
    assert len(local.done) == len(STUDY) == 12
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        pids = {w.pid for w in cluster.workers.values()}
        assert len(pids) == 2
        sweep.run_study(STUDY, tmp_path / 'remote', scheduler=cluster.scheduler_address,
                        batch=6)   # two tasks: six pid runs, six mfaflc runs, each one batch
    assert ((tmp_path / 'remote' / RESULTS).read_text()
            == (tmp_path / 'local' / RESULTS).read_text())
