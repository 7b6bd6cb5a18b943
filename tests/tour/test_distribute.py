"""Tours solved by worker processes or a Dask cluster are the serial tours."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tspbot.errors import ParameterError, TspBotError
from tspbot.tour import solve_tour
from tspbot.tour.distribute import TourBatch, TourJob, solve_tours


def _jobs():
    rng = np.random.default_rng(7)
    return [TourJob(rng.uniform(0, 200, (n, 2)), max_kicks=n, seed=s, closed=c)
            for n, s, c in ((800, 1, True), (500, 2, False))]


def _serial(jobs):
    return [solve_tour(j.points, max_kicks=j.max_kicks, seed=j.seed, closed=j.closed).order for j in jobs]


def _is_tour(order, n):
    return np.array_equal(np.sort(order), np.arange(n))


SCRIPT = """
import sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_distribute import _jobs
from tspbot.tour.distribute import solve_tours
print("top level ran")  # a user's script without the __main__ guard: the workers must not rerun it
np.save({out!r}, np.concatenate([o for o, _ in solve_tours(_jobs(), workers=2)]))
"""


def test_worker_processes_give_the_serial_tours(tmp_path):
    out = tmp_path / "orders.npy"
    script = tmp_path / "user_script.py"
    script.write_text(SCRIPT.format(tests=str(Path(__file__).parent), out=str(out)))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.count("top level ran") == 1
    jobs = _jobs()
    got = np.load(out)
    ref = _serial(jobs)
    np.testing.assert_array_equal(got, np.concatenate(ref))
    assert all(_is_tour(o, len(j.points)) for o, j in zip(ref, jobs, strict=True))


def test_a_local_dask_cluster_gives_the_serial_tours():
    pytest.importorskip("distributed", reason="Dask is in the test extra; install tspbot[test]")
    jobs = _jobs()
    got = solve_tours(jobs, workers=2, scheduler="local")
    for (order, _), ref in zip(got, _serial(jobs), strict=True):
        np.testing.assert_array_equal(order, ref)


def test_one_worker_solves_each_tour_when_asked():
    jobs = _jobs()[:2]
    with TourBatch(jobs, workers=1) as batch:
        np.testing.assert_array_equal(batch.result(1)[0], _serial(jobs)[1])


def test_bad_workers_and_unreachable_scheduler(monkeypatch):
    import tspbot.tour.distribute as dist

    monkeypatch.setattr(dist, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(ParameterError, match="workers"):
        solve_tours(_jobs(), workers=0)
    pytest.importorskip("distributed", reason="Dask is in the test extra; install tspbot[test]")
    with pytest.raises(TspBotError, match="cannot reach the Dask scheduler"):
        solve_tours(_jobs(), scheduler="tcp://127.0.0.1:9")
