"""Executors on real PyBullet: serial, 2 processes and a Dask local cluster give bit-identical
outcomes; a worker killed mid-chunk (os._exit / SIGKILL) is replaced and its genomes re-run; a
Python exception in a rollout is raised in the caller (genome index in the message), not a crash."""

from __future__ import annotations

import os
import signal
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from e2r.runs.executors import DaskExecutor, ProcessExecutor, SerialExecutor, make_executor
from e2r.outcome import Outcomes

pytestmark = pytest.mark.sim

POISON = 0.987654  # genome[0] value that makes CrashingTask kill its worker


class TwoArgError(Exception):
    """An exception that cannot be rebuilt from one message (nor unpickled)."""

    def __init__(self, what: str, code: int) -> None:
        super().__init__(f"{what} (code {code})")
        self.code = code


class CrashingTask:
    """A real task whose worker dies on genomes starting with POISON: always (``marker`` None), or
    only the first time (``marker``: a file created at the first crash)."""

    def __init__(self, task, how: str = "exit", marker: str | None = None) -> None:
        self.inner, self.how, self.marker = task, how, marker

    @property
    def controller(self):
        return self.inner.controller

    @property
    def world(self):
        return self.inner.world

    def evaluate(self, genomes: np.ndarray) -> Outcomes:
        if np.any(np.isclose(genomes[:, 0], POISON)):
            if self.how == "raise":  # a Python exception in the rollout: the process lives on
                raise ValueError(f"poisoned genome (gene 0 = {POISON})")
            if self.how == "raise_custom":
                raise TwoArgError("poisoned", 2)
            if self.marker is None or not os.path.exists(self.marker):
                if self.marker is not None:
                    Path(self.marker).touch()
                if self.how == "sigkill":
                    os.kill(os.getpid(), signal.SIGKILL)
                os._exit(3)
        return self.inner.evaluate(genomes)

    def close(self) -> None:
        self.inner.close()


def assert_same(a: Outcomes, b: Outcomes, rows=None) -> None:
    rows = slice(None) if rows is None else rows
    for f in fields(Outcomes):
        x, y = getattr(a, f.name)[rows], getattr(b, f.name)[rows]
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f.name


@pytest.fixture(scope="module")
def genomes(claw_genomes) -> np.ndarray:
    """2 stored successes, 2 stored failures and 3 random genomes."""
    ok = claw_genomes["success"][[0, 5]]
    bad = np.concatenate([claw_genomes["push"], claw_genomes["failed_grasps"]])
    rnd = np.random.default_rng(7).uniform(-1, 1, (3, ok.shape[1]))
    return np.concatenate([ok, bad, rnd])


@pytest.fixture(scope="module")
def serial(claw_task, genomes) -> Outcomes:
    return SerialExecutor(claw_task).evaluate(genomes)


def test_serial_outcomes_match_the_stored_ones(serial, claw_genomes):
    assert serial.success[:2].all() and not serial.success[2:4].any()
    assert serial.t_touch[0] == claw_genomes["success_t_touch"][0]
    assert serial.t_touch[2] == claw_genomes["push_t_touch"][0]


def test_process_pool_is_bit_identical_to_serial(claw_task, genomes, serial):
    with ProcessExecutor(claw_task, workers=2, chunk_size=2) as ex:
        first = ex.evaluate(genomes)
        again = ex.evaluate(genomes[::-1])  # the same worlds, other rollouts in between
    assert_same(serial, first)
    assert_same(serial, _reverse(again))


def _reverse(o: Outcomes) -> Outcomes:
    return Outcomes(**{f.name: getattr(o, f.name)[::-1] for f in fields(Outcomes)})


def test_dask_local_cluster_is_bit_identical_to_serial(claw_task, genomes, serial):
    pytest.importorskip("dask.distributed")
    with DaskExecutor(claw_task, workers=2, chunk_size=3) as ex:
        out = ex.evaluate(genomes)
    assert_same(serial, out)


def test_transient_worker_crash_is_rerun_and_loses_nothing(claw_task, genomes, serial, tmp_path):
    g = genomes.copy()
    g[5, 0] = POISON  # a random genome: kills its worker once, then runs normally
    ref = SerialExecutor(claw_task).evaluate(g)
    task = CrashingTask(claw_task, "sigkill", marker=str(tmp_path / "crashed"))
    with ProcessExecutor(task, workers=2, chunk_size=3) as ex:
        out = ex.evaluate(g)
        assert ex.stats["crashes"] == 1 and ex.stats["replaced_workers"] == 1
        assert ex.stats["invalid_after_crash"] == 0
        again = ex.evaluate(genomes)  # the replacement worker works
    assert (tmp_path / "crashed").exists()
    assert_same(ref, out)
    assert_same(serial, again)


def test_genome_that_kills_twice_is_marked_invalid(claw_task, genomes, serial, caplog):
    g = genomes.copy()
    g[1, 0] = POISON  # always kills (os._exit)
    task = CrashingTask(claw_task, "exit")
    with caplog.at_level("WARNING", logger="e2r.runs.executors"), ProcessExecutor(task, workers=2, chunk_size=4) as ex:
        out = ex.evaluate(g)
        assert ex.stats["crashes"] == 2 and ex.stats["invalid_after_crash"] == 1
    assert not out.valid[1] and not out.success[1] and out.t_touch[1] == -1
    others = np.array([i for i in range(len(g)) if i != 1])
    assert_same(serial, out, others)  # every other rollout is there, as in the serial run
    assert "genome 1 killed 2 workers" in caplog.text


def test_dask_genome_that_kills_workers_is_marked_invalid(claw_task, genomes, serial):
    pytest.importorskip("dask.distributed")
    g = genomes[:4].copy()
    g[2, 0] = POISON
    with DaskExecutor(CrashingTask(claw_task, "exit"), workers=2, chunk_size=2) as ex:
        out = ex.evaluate(g)
        assert ex.stats["invalid_after_crash"] == 1
    assert not out.valid[2]
    assert_same(serial, out, np.array([0, 1, 3]))


def test_make_executor_defaults_and_bad_input(claw_task):
    assert isinstance(make_executor(claw_task, None, 1), SerialExecutor)
    from e2r.errors import E2RError

    with pytest.raises(E2RError, match="unknown executor"):
        make_executor(claw_task, "threads", 2)
    with pytest.raises(E2RError, match="--workers must be >= 1"):
        ProcessExecutor(claw_task, workers=0)


class BrokenWorldTask(CrashingTask):
    """A task whose world cannot be built in the worker."""

    @property
    def world(self):
        raise RuntimeError("settling refused: the object tipped over")


def test_world_build_failure_is_a_clear_error_not_a_crash_loop(claw_task, genomes):
    from e2r.errors import E2RError

    with ProcessExecutor(BrokenWorldTask(claw_task), workers=2) as ex:
        with pytest.raises(E2RError, match="could not build the simulation: RuntimeError: settling refused"):
            ex.evaluate(genomes[:2])


def test_worker_that_died_idle_is_replaced_without_blame(claw_task, genomes, serial):
    with ProcessExecutor(claw_task, workers=2) as ex:
        ex.evaluate(genomes[:2])
        victim = ex._pool[0].process
        os.kill(victim.pid, signal.SIGKILL)
        victim.join(5)
        out = ex.evaluate(genomes)
        assert ex.stats["invalid_after_crash"] == 0 and ex.stats["replaced_workers"] >= 1
    assert_same(serial, out)


def test_rollout_exception_is_raised_by_every_executor_with_the_genome_index(claw_task, genomes, serial):
    g = genomes[:6].copy()
    g[4, 0] = POISON
    task = CrashingTask(claw_task, "raise")
    with pytest.raises(ValueError, match="poisoned genome"):
        SerialExecutor(task).evaluate(g)
    with ProcessExecutor(task, workers=2, chunk_size=2) as ex:
        with pytest.raises(ValueError, match=r"rollout of genome 4 .*raised builtins.ValueError: poisoned genome") as info:
            ex.evaluate(g)
        assert info.value.genome_index == 4 and isinstance(info.value.__cause__, ValueError)
        assert any(n.startswith("worker traceback") and "poisoned genome" in n for n in info.value.__notes__)
        assert ex.stats["crashes"] == 0 and ex.stats["replaced_workers"] == 0  # no worker died
        assert_same(serial, ex.evaluate(genomes))  # the same pool goes on
    with ProcessExecutor(CrashingTask(claw_task, "raise_custom"), workers=2, chunk_size=2) as ex:
        from e2r.runs.executors import RolloutError

        with pytest.raises(RolloutError, match=r"genome 4 .*TwoArgError: poisoned \(code 2\)"):
            ex.evaluate(g)
        assert ex.stats["crashes"] == 0


def test_dask_rollout_exception_is_raised_with_the_genome_index(claw_task, genomes, serial):
    pytest.importorskip("dask.distributed")
    g = genomes[:4].copy()
    g[3, 0] = POISON
    with DaskExecutor(CrashingTask(claw_task, "raise"), workers=2, chunk_size=2) as ex:
        with pytest.raises(ValueError, match=r"rollout of genome 3 .*Dask worker.*poisoned genome") as info:
            ex.evaluate(g)
        assert info.value.genome_index == 3
        assert ex.stats["crashes"] == 0 and ex.stats["invalid_after_crash"] == 0
        assert_same(serial, ex.evaluate(genomes[:4]), np.arange(4))
