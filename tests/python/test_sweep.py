"""Isometric activation × angle sweep on dask.distributed (examples/gait/sweep.py).

A 2 × 2 grid on mesh.level 0, run once in this process and once on a LocalCluster of two
worker processes; each worker reuses one MyoFEM instance through fmi2Reset.
"""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "examples" / "gait"))
import sweep  # noqa: E402

ACTS, ANGLES = (0.5, 1.0), (0.0, 30.0)


@pytest.fixture(scope="module")
def serial():
    if not sweep.MYOFEM.is_file():
        pytest.fail(f"{sweep.MYOFEM} missing: run `cargo build --release && target/release/myofem fmu`")
    return sweep.run_serial(sweep.grid(ACTS, ANGLES), level=0)


@pytest.fixture(scope="module")
def distributed_run(serial):
    from distributed import Client

    # the same points twice, so that each worker certainly runs a point after a reset
    points = sweep.grid(ACTS, ANGLES) * 2
    with sweep.local_cluster(2) as cluster, Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        res = sweep.run_dask(client, points, level=0)
        pids = client.run(lambda: __import__("os").getpid())
        per_worker = client.run(lambda: len(__import__("sweep")._INSTANCES))
    return res, pids, per_worker


def test_force_rises_with_activation(serial):
    by = {(r[0], r[1]): r for r in serial}
    for th in ANGLES:
        f_half, f_full = by[(0.5, th)][2], by[(1.0, th)][2]
        assert 20.0 < f_half < f_full < 400.0, (th, f_half, f_full)
    # geometry outputs are physical (m, rad)
    for r in serial:
        assert 0.03 < r[4] < 0.15 and 0.0 < r[6] < 0.6


def test_reset_reuse_is_exact(serial):
    """The one instance of this process, reset and rerun on the first point, reproduces it."""
    again = sweep.run_serial(sweep.grid(ACTS, ANGLES)[:1], level=0)
    assert sweep.identical(again, serial[:1])


def test_dask_sweep_equals_the_single_process_run_bit_for_bit(serial, distributed_run):
    res, pids, per_worker = distributed_run
    assert len(set(pids.values())) == 2  # two worker processes
    assert sorted(per_worker.values()) == [1, 1]  # one FMU instance in each
    assert sweep.identical(res[:4], serial)
    assert sweep.identical(res[4:], serial)
    assert not sweep.identical(serial[:1], serial[1:2])  # the comparison can fail
