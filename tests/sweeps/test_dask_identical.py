"""On a real dask.distributed LocalCluster (loopback, 2 worker processes) the sweeps give bit-identical results
to the process pool and to this process: a 7×7 × 1 s lqr ROA map and a small robustness study.

One cluster serves the whole module (starting one takes seconds on a busy 2-core host); it is left by
an exception, so the error path of `open_executor` is the one checked to stop its worker processes.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import distributed  # not importorskip: the test extra installs it, and a skip would hide a missing install in CI
import numpy as np
import psutil
import pytest
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.roa import RoaGrid, RoaResult, roa_settings, run_roa
from acrobot_hil.robustness.study import StudyResult, run_studies
from acrobot_hil.sim.batch import BatchResult, Outcome
from acrobot_hil.sweeps.executors import ExecutorSpec, open_executor

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

CFG = AcrobotConfig()
LIMIT = 150.0
KINDS = ("lqr", "pfl")


def _roa(executor: Any, chunk: int = 7) -> RoaResult:
    # 7 chunks of 7 cases: more tasks than workers, so both workers take several.
    settings = replace(roa_settings(CFG, duration=1.0), chunk_size=chunk)
    return run_roa(CFG, "lqr", RoaGrid.regular(7, 7), settings, LIMIT, executor=executor)


def _study(executor: Any) -> list[StudyResult]:
    return run_studies(CFG, KINDS, starts=2, seed=3, duration=1.0, torque_limit=LIMIT, executor=executor)


class _LeaveByError(Exception):
    pass


@dataclass
class DaskRun:
    roa: RoaResult
    roa_via_address: RoaResult
    alive_after_second_client: bool
    study: list[StudyResult]
    scheduler: str
    workers: list[str]
    worker_pids: list[int]
    task_pids: set[int]


@pytest.fixture(scope="module")
def dask_run() -> DaskRun:
    got: dict[str, Any] = {}
    with pytest.raises(_LeaveByError), open_executor(ExecutorSpec("dask"), 2) as ex:
        assert ex is not None
        client = distributed.default_client()
        got["scheduler"] = client.scheduler.address
        got["workers"] = sorted(client.scheduler_info()["workers"])
        got["worker_pids"] = sorted(client.run(os.getpid).values())
        got["task_pids"] = {f.result() for f in [ex.submit(os.getpid) for _ in range(8)]}
        got["roa"] = _roa(ex)
        got["study"] = _study(ex)
        # dask:ADDRESS: a second client of the same (running) scheduler; closing it leaves the cluster up.
        with open_executor(ExecutorSpec("dask", got["scheduler"]), 0) as via_address:
            got["roa_via_address"] = _roa(via_address)
        got["alive_after_second_client"] = sorted(client.scheduler_info()["workers"]) == got["workers"]
        raise _LeaveByError
    return DaskRun(**got)


def _assert_same_batch(a: BatchResult, b: BatchResult) -> None:
    for f in fields(BatchResult):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "final":
            for u, v in zip(x, y, strict=True):
                np.testing.assert_array_equal(u, v, strict=True)
        else:
            np.testing.assert_array_equal(x, y, strict=True)


def test_the_cluster_is_on_loopback_with_two_worker_processes(dask_run: DaskRun) -> None:
    assert dask_run.scheduler.startswith("tcp://127.0.0.1:")
    assert len(dask_run.workers) == 2 and all(w.startswith("tcp://127.0.0.1:") for w in dask_run.workers)
    assert os.getpid() not in dask_run.worker_pids and len(set(dask_run.worker_pids)) == 2
    assert dask_run.task_pids <= set(dask_run.worker_pids)  # tasks ran in the workers, not here


def test_leaving_by_an_error_stops_the_worker_processes(dask_run: DaskRun) -> None:
    # cluster.close() returns once the nannies have stopped their workers; allow a busy host time to reap.
    _, alive = psutil.wait_procs([p for p in map(_process, dask_run.worker_pids) if p is not None], timeout=60)
    assert not alive, [p.pid for p in alive]
    with pytest.raises(ValueError):
        distributed.default_client()  # the client is closed too


def _process(pid: int) -> psutil.Process | None:
    try:
        return psutil.Process(pid)
    except psutil.NoSuchProcess:
        return None


def test_roa_map_is_bit_identical_to_the_process_pool_and_to_this_process(dask_run: DaskRun) -> None:
    with open_executor(ExecutorSpec("process"), 2) as pool:
        pooled = _roa(pool)
    here = _roa(None)
    one_chunk = _roa(None, chunk=49)
    got = dask_run.roa.result
    # Not a trivial map: some starts converge, most do not, and the raw demand exceeds the clamp.
    n_conv = int(np.count_nonzero(got.outcome == Outcome.CONVERGED))
    assert 0 < n_conv < len(got) == 49
    assert float(got.peak_torque_raw.max()) > LIMIT
    _assert_same_batch(got, pooled.result)
    _assert_same_batch(got, here.result)
    _assert_same_batch(got, dask_run.roa_via_address.result)  # dask:ADDRESS
    _assert_same_batch(got, one_chunk.result)  # no noise in the sweep: the chunking does not matter either
    assert dask_run.alive_after_second_client


def test_robustness_study_is_bit_identical_to_the_process_pool_and_to_this_process(dask_run: DaskRun) -> None:
    with open_executor(ExecutorSpec("process"), 2) as pool:
        pooled = _study(pool)
    here = _study(None)
    got = dask_run.study
    assert [r.controller for r in got] == list(KINDS)  # in the order asked, whatever finished first
    for d, p, h in zip(got, pooled, here, strict=True):
        assert d.controller == p.controller == h.controller
        assert d.levels == p.levels == h.levels
        for other in (p, h):
            np.testing.assert_array_equal(d.success, other.success, strict=True)
            np.testing.assert_array_equal(d.peak_torque, other.peak_torque, strict=True)
            assert d.result is not None and other.result is not None
            _assert_same_batch(d.result, other.result)
    # The noisy levels make the comparison meaningful: the studies differ between controllers,
    # and the final states are not all at rest.
    a, b = got[0].result, got[1].result
    assert a is not None and b is not None
    assert not np.array_equal(a.final.theta_a, b.final.theta_a)
    assert math.isfinite(float(np.abs(a.final.omega_p).max())) and float(np.abs(a.final.omega_p).max()) > 0.0


def test_cli_roa_and_robust_with_executor_dask_write_the_same_files_as_this_process(tmp_path: Path) -> None:
    # Against the default (no --workers: this process); the pool is compared above, at the library level.
    runs = {
        "roa": ["roa", "--controller", "lqr", "--grid", "7", "--duration", "1", "--chunk", "7"],
        "robust": ["robust", "--controller", "lqr", "--controller", "pfl", "--starts", "2", "--duration", "1"],
    }
    dask_workers = {"roa": "2", "robust": "1"}  # a one-worker cluster runs both studies, one after the other
    for cmd, args in runs.items():
        outs = []
        for extra in (["--executor", "dask", "--workers", dask_workers[cmd]], []):
            out = tmp_path / f"{cmd}-{len(extra)}"
            res = CliRunner().invoke(app, [*args, *extra, "--no-progress", "--out", str(out)])
            assert res.exit_code == 0, res.output
            outs.append(out)
        a, b = outs
        files = sorted(p.name for p in a.iterdir() if p.suffix in (".csv", ".json", ".md"))
        assert files and files == sorted(p.name for p in b.iterdir() if p.suffix in (".csv", ".json", ".md"))
        for name in files:
            if name.startswith("roa-") and name.endswith(".json"):
                # The summary holds the wall time, which differs; everything else must not.
                sa, sb = (json.loads((d / name).read_text(encoding="utf-8")) for d in (a, b))
                assert sa.pop("wall_time_s") > 0.0 and sb.pop("wall_time_s") > 0.0
                assert sa == sb and sa["cases"] == 49
            else:
                assert (a / name).read_bytes() == (b / name).read_bytes(), name
