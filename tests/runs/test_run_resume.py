"""Resume is exact from every checkpoint: interrupt after each of generations 0..6 and resume; the
final checkpoint arrays, the repertoire and every metrics line but the wall time equal the
uninterrupted run's. All four algorithms on synthetic outcomes (fast), E2R on PyBullet, and one
real SIGINT through the command line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from e2r import load_repertoire
from e2r.runs.run import RunConfig, run
from e2r.runs.storage import load_tree

sys.path.insert(0, str(Path(__file__).parent))
from test_run import toy_evaluate  # noqa: E402


def _assert_same_tree(a, b, path="") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), path
        for k in a:
            _assert_same_tree(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_tree(x, y, f"{path}/{i}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, path


def assert_same_run(full: Path, cut: Path) -> None:
    (sa, ma), (sb, mb) = load_tree(full / "checkpoint.npz"), load_tree(cut / "checkpoint.npz")
    _assert_same_tree(sa, sb)
    ma.pop("wall_s"), mb.pop("wall_s")
    assert ma == mb
    ra, rb = load_repertoire(full), load_repertoire(cut)
    assert set(ra.arrays) == set(rb.arrays)
    for k in ra.arrays:
        np.testing.assert_array_equal(ra.arrays[k], rb.arrays[k], err_msg=k)

    def lines(d):
        return [{k: v for k, v in json.loads(x).items() if k != "wall_s"} for x in (d / "metrics.jsonl").read_text().splitlines()]

    assert lines(full) == lines(cut)


PARAMS = {"e2r": {"mu": 12, "lambda_": 6, "g_r": 2, "g_i": 3}, "nsmbs": {"mu": 12, "lambda_": 6},
          "ns": {"mu": 12, "lambda_": 6}, "random": {"mu": 12, "lambda_": 6}}


@pytest.mark.parametrize("algo", ["e2r", "nsmbs", "ns", "random"])
def test_resume_after_each_generation_is_exact(tmp_path, algo):
    cfg = RunConfig(algo=algo, budget=12 + 6 * 9, seed=4, checkpoint_every=3, params=PARAMS[algo])
    run(cfg, tmp_path / "full", progress=False, evaluate=toy_evaluate)
    for k in range(7):  # stop after generation k (k + 1 generations of this call), then resume
        d = tmp_path / f"cut{k}"
        run(cfg, d, progress=False, evaluate=toy_evaluate, stop_after=k + 1)
        assert json.loads((d / "summary.json").read_text())["generations"] == k
        run(cfg, d, resume=True, progress=False, evaluate=toy_evaluate)
        assert_same_run(tmp_path / "full", d)


@pytest.mark.sim
def test_e2r_resume_from_generation_0_is_exact_in_pybullet(tmp_path):
    """The case of issue 13 in small: a checkpoint after generation 0, resumed in a new world."""
    cfg = RunConfig(algo="e2r", budget=4 + 4 * 3, seed=0, params={"mu": 4, "lambda_": 4})
    run(cfg, tmp_path / "full", progress=False, executor="serial")
    run(cfg, tmp_path / "cut", progress=False, executor="serial", stop_after=1)
    run(cfg, tmp_path / "cut", resume=True, progress=False, executor="serial")
    assert_same_run(tmp_path / "full", tmp_path / "cut")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "e2r.cli", *args]


@pytest.mark.sim
def test_sigint_after_generation_0_then_resume_is_exact(tmp_path):
    common = ["--budget", "16", "--mu", "4", "--lambda", "4", "--seed", "2", "--executor", "serial", "--no-progress"]
    subprocess.run(_cli("run", *common, "--out", str(tmp_path / "full")), check=True, capture_output=True)
    cut = tmp_path / "cut"
    proc = subprocess.Popen(_cli("run", *common, "--out", str(cut)), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        m = cut / "metrics.jsonl"
        if m.exists() and m.read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal arrived")
    assert proc.returncode == 130 and "resume with: e2r run --resume" in err and "Traceback" not in err
    res = subprocess.run(_cli("run", "--resume", str(cut), "--no-progress", "--executor", "serial"),
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert_same_run(tmp_path / "full", cut)
    log = (cut / "run.log").read_text()
    assert "generation 0:" in log and "stopped:" in log and "finished:" in log
