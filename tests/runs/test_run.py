"""The run loop: outputs, refusal to clobber, checkpoints and resume (a real SIGKILL included)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from e2r import E2RError
from e2r.outcome import apply_eligibility, empty_outcomes
from e2r import load_repertoire
from e2r.runs.run import RunConfig, run
from e2r.runs.storage import load_tree

SMALL = {"mu": 12, "lambda_": 6, "g_r": 2}


def toy_evaluate(genomes: np.ndarray):
    """Deterministic synthetic outcomes: touched when gene 0 > 0, success when also gene 1 > 0.3."""
    n = len(genomes)
    out = empty_outcomes(n, 8)
    out.valid[:] = genomes[:, 2] > -0.95
    out.touched[:] = genomes[:, 0] > 0.0
    out.success[:] = out.touched & (genomes[:, 1] > 0.3)
    out.t_touch[:] = np.where(out.touched, 3, -1)
    for name, d in (("b1", 3), ("b2", 3), ("b4", 3)):
        getattr(out, name)[:] = genomes[:, :d]
    for name in ("b3", "b5"):
        q = genomes[:, 3:7] + 1e-3
        getattr(out, name)[:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    out.contact_point[:] = genomes[:, 7:10] * 0.05
    out.ee_path[:] = genomes[:, None, :3]
    out.lift[:] = genomes[:, 1]
    return apply_eligibility(out)


def test_run_writes_documented_outputs(tmp_path):
    cfg = RunConfig(algo="e2r", budget=120, seed=3, params=SMALL)
    summary = run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate)
    d = tmp_path / "r"
    for name in ("config.json", "checkpoint.npz", "metrics.jsonl", "repertoire.npz", "repertoire.json", "summary.json"):
        assert (d / name).exists(), name
    assert summary["rollouts"] <= 120 and summary["rollouts"] == 12 + 6 * ((120 - 12) // 6)
    assert summary["successes"] > 0 and summary["first_success_rollout"] is not None
    assert set(summary) >= {"robot", "object", "algo", "seed", "budget", "rollouts", "successes",
                            "first_success_rollout", "wall_s", "versions"}
    rep = load_repertoire(d)
    assert len(rep) == summary["successes"]
    assert rep.genome.shape == (len(rep), 22)
    assert (rep.genome[:, 0] > 0).all() and (rep.genome[:, 1] > 0.3).all()  # they are successes
    assert rep.rollout_index.min() == summary["first_success_rollout"]
    assert rep.path(0).shape == (8, 3)
    lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    assert lines[-1]["rollouts"] == summary["rollouts"] and lines[-1]["successes"] == summary["successes"]
    assert set(lines[-1]["eligible"]) == {"b1", "b2", "b3", "b4", "b5"}
    conf = json.loads((d / "config.json").read_text())
    assert conf["run"]["params"]["mu"] == 12 and conf["run"]["params"]["k"] == 15  # resolved defaults
    assert conf["run"]["params"]["eligibility"] == "qd_grasp"  # the authors' qd_grasp code's convention


@pytest.mark.parametrize("algo", ["random", "ns", "nsmbs", "e2r"])
def test_every_algorithm_runs_the_same_loop(tmp_path, algo):
    s = run(RunConfig(algo=algo, budget=60, params={"mu": 12, "lambda_": 6}), tmp_path / algo, progress=False,
            evaluate=toy_evaluate)
    assert s["rollouts"] == 60 and s["algo"] == algo


def test_existing_dir_is_not_clobbered(tmp_path):
    cfg = RunConfig(budget=24, params=SMALL)
    run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate)
    with pytest.raises(E2RError, match="already holds a run"):
        run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate)
    run(cfg, tmp_path / "r", force=True, progress=False, evaluate=toy_evaluate)


def test_stop_and_resume_equals_uninterrupted(tmp_path):
    cfg = RunConfig(algo="e2r", budget=150, seed=1, checkpoint_every=2, params=SMALL)
    full = run(cfg, tmp_path / "full", progress=False, evaluate=toy_evaluate)
    run(cfg, tmp_path / "cut", progress=False, evaluate=toy_evaluate, stop_after=7)
    resumed = run(cfg, tmp_path / "cut", resume=True, progress=False, evaluate=toy_evaluate)
    assert resumed["rollouts"] == full["rollouts"] and resumed["successes"] == full["successes"]
    a, b = load_repertoire(tmp_path / "full"), load_repertoire(tmp_path / "cut")
    for k in a.arrays:
        np.testing.assert_array_equal(a.arrays[k], b.arrays[k])
    ma = (tmp_path / "full" / "metrics.jsonl").read_text().splitlines()
    mb = (tmp_path / "cut" / "metrics.jsonl").read_text().splitlines()
    strip = lambda lines: [{k: v for k, v in json.loads(x).items() if k != "wall_s"} for x in lines]  # noqa: E731
    assert strip(ma) == strip(mb)


def test_corrupt_or_foreign_checkpoint_is_refused_and_kept(tmp_path):
    cfg = RunConfig(budget=48, params=SMALL)
    run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate)
    ck = tmp_path / "r" / "checkpoint.npz"
    other = RunConfig(budget=96, seed=9, params=SMALL)
    with pytest.raises(E2RError, match="another configuration"):
        run(other, tmp_path / "r", resume=True, progress=False, evaluate=toy_evaluate)
    ck.write_bytes(ck.read_bytes()[:100])
    before = ck.read_bytes()
    with pytest.raises(E2RError, match="corrupt"):
        run(cfg, tmp_path / "r", resume=True, progress=False, evaluate=toy_evaluate)
    assert ck.read_bytes() == before  # never overwritten


def test_checkpoint_holds_no_pickle(tmp_path):
    run(RunConfig(budget=48, params=SMALL), tmp_path / "r", progress=False, evaluate=toy_evaluate)
    with np.load(tmp_path / "r" / "checkpoint.npz", allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)
    state, meta = load_tree(tmp_path / "r" / "checkpoint.npz")
    assert state["n_evaluated"] == 48 and meta["rollouts"] == 48


def test_unknown_hyper_parameter_is_named():
    with pytest.raises(E2RError, match="unknown hyper-parameter"):
        RunConfig(params={"mue": 3}).resolved()
    with pytest.raises(E2RError, match="unknown algorithm"):
        RunConfig(algo="cmaes").resolved()


def _cli(*args):
    return [sys.executable, "-m", "e2r.cli", *args]


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
SEEDED = ["--mu", "8", "--lambda", "8", "--g-r", "2"]
"""Small E2R (mu = lambda = 8, G_R = 2, to stay within seconds of CPU) seeded with stored grasps."""


def _seed_file(tmp_path) -> Path:
    """Four stored kuka_claw + pb_mug successes (tests/fixtures/kuka_claw_pb_mug.npz) as a .npy."""
    with np.load(FIXTURES / "kuka_claw_pb_mug.npz") as d:
        seeds = d["success"][[0, 3, 5, 8]]
    path = tmp_path / "seeds.npy"
    np.save(path, seeds)
    return path


def _metrics(d: Path) -> list[dict]:
    return [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.sim
def test_seeded_e2r_regenerates_explores_refines_and_finds_new_real_grasps(tmp_path):
    """Real physics past the first grasp: E2R seeded (``--init-genomes``) with 4 stored successes.
    Every count is read from the run's own metrics.jsonl, checkpoint and repertoire."""
    seeds = _seed_file(tmp_path)
    res = subprocess.run(_cli("run", "--algo", "e2r", "--budget", "48", "--seed", "0", *SEEDED, "--no-progress",
                              "--workers", "1", "--init-genomes", str(seeds), "--out", str(tmp_path / "r")),
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    d = tmp_path / "r"
    conf = json.loads((d / "config.json").read_text())
    assert conf["run"]["init_genomes"] == str(seeds)
    assert conf["init_genomes"]["rows"] == 4 and conf["init_genomes"]["used"] == 4
    np.testing.assert_array_equal(np.load(d / "init_genomes.npy"), np.load(seeds))  # kept with the run
    lines = _metrics(d)
    assert [x["generation"] for x in lines] == [0, 1, 2, 3, 4, 5]
    assert lines[0]["batch_successes"] >= 4  # the stored grasps still succeed in generation 0
    # regenerations at generations 2 and 4 (G_R = 2); never an impatience restart
    assert [x["regenerations"] for x in lines] == [0, 0, 1, 1, 2, 2] and lines[-1]["restarts"] == 0
    state, _ = load_tree(d / "checkpoint.npz")
    assert state["e2r"]["n_regenerations"] == 2 and len(state["e2r"]["last_regeneration"]) > 0
    ops = {k: sum(x["operators"][k] for x in lines[1:]) for k in ("gaussian", "explore", "refine")}
    assert ops["gaussian"] == 0 and ops["explore"] > 0 and ops["refine"] > 0  # a_s non-empty from gen 1 on
    assert ops["explore"] + ops["refine"] == 5 * 8
    rep = load_repertoire(d)
    summary = json.loads((d / "summary.json").read_text())
    new = rep.generation >= 1
    assert new.sum() >= 1, "no new success after the stored ones"
    assert new.sum() == sum(x["batch_successes"] for x in lines[1:]) == summary["successes"] - lines[0]["batch_successes"]
    seeds_g = np.load(seeds)
    assert not any((np.abs(seeds_g - g).max(axis=1) == 0).any() for g in rep.genome[new])  # new genomes
    from e2r import make_task

    task = make_task("kuka_claw", "pb_mug")
    try:  # a new success is a real grasp: re-evaluated, it succeeds with the stored first touch
        i = int(np.flatnonzero(new)[0])
        again = task.evaluate(rep.genome[i : i + 1])
    finally:
        task.close()
    assert again.success[0] and again.t_touch[0] == rep.t_touch[i]


@pytest.mark.sim
def test_bad_init_genomes_file_is_one_line(tmp_path):
    np.save(tmp_path / "wrong.npy", np.zeros((3, 5)))
    res = subprocess.run(_cli("run", "--budget", "8", "--mu", "8", "--init-genomes", str(tmp_path / "wrong.npy"),
                              "--out", str(tmp_path / "r")), capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "must have shape (k, 22)" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def _kill_when(proc, path: Path, ready, what: str) -> None:
    deadline = time.time() + 300
    while not ready():
        assert proc.poll() is None, f"the run ended before {what}: nothing was interrupted"
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL


@pytest.mark.sim
def test_sigkill_mid_run_then_resume_matches_uninterrupted(tmp_path):
    """Real `e2r run` subprocesses (real physics) seeded with stored grasps, killed with SIGKILL
    mid-run, once with only the generation-0 checkpoint on disk and once later, then resumed: each
    ends in the uninterrupted run's state, metrics and (non-empty) repertoire."""
    seeds = _seed_file(tmp_path)
    budget = 32  # generations 0..3; regeneration at generation 2
    common = ["run", "--algo", "e2r", "--budget", str(budget), "--seed", "5", *SEEDED, "--no-progress",
              "--workers", "1", "--init-genomes", str(seeds)]
    subprocess.run(_cli(*common, "--checkpoint-every", "1", "--out", str(tmp_path / "full")), check=True,
                   capture_output=True)
    n_lines = lambda d: len((d / "metrics.jsonl").read_text().splitlines()) if (d / "metrics.jsonl").exists() else 0  # noqa: E731
    # (a) checkpoint only at generation 0 (period 1000), killed after generation 1 was logged
    cut0 = tmp_path / "cut0"
    proc = subprocess.Popen(_cli(*common, "--checkpoint-every", "1000", "--out", str(cut0)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _kill_when(proc, cut0, lambda: n_lines(cut0) >= 2, "generation 1")
    # (b) checkpoint every generation, killed after generation 2 was logged
    cut2 = tmp_path / "cut2"
    proc = subprocess.Popen(_cli(*common, "--checkpoint-every", "1", "--out", str(cut2)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _kill_when(proc, cut2, lambda: n_lines(cut2) >= 3, "generation 2")
    killed = {}
    for d in (cut0, cut2):
        state, _ = load_tree(d / "checkpoint.npz")
        killed[d.name] = int(state["n_evaluated"])
        assert killed[d.name] < budget and not (d / "summary.json").exists()  # really killed mid-run
    assert killed["cut0"] == 8  # the generation-0 checkpoint
    assert 8 < killed["cut2"] < budget
    sa, _ = load_tree(tmp_path / "full" / "checkpoint.npz")
    a = load_repertoire(tmp_path / "full")
    assert len(a) >= 4 and sa["e2r"]["n_regenerations"] == 1
    for d in (cut0, cut2):
        res = subprocess.run(_cli("run", "--resume", str(d), "--no-progress", "--workers", "1"), capture_output=True,
                             text=True)
        assert res.returncode == 0, res.stderr
        sb, _ = load_tree(d / "checkpoint.npz")
        assert sa["n_evaluated"] == sb["n_evaluated"] == budget
        np.testing.assert_array_equal(sa["population"]["genomes"], sb["population"]["genomes"])
        for k, v in sa["population"]["outcomes"].items():
            np.testing.assert_array_equal(v, sb["population"]["outcomes"][k])
        assert sa["e2r"]["n_regenerations"] == sb["e2r"]["n_regenerations"]
        np.testing.assert_array_equal(sa["e2r"]["last_regeneration"], sb["e2r"]["last_regeneration"])
        b = load_repertoire(d)
        assert len(b) == len(a)
        for k in a.arrays:
            np.testing.assert_array_equal(a.arrays[k], b.arrays[k])
        strip = lambda lines: [{k: v for k, v in x.items() if k != "wall_s"} for x in lines]  # noqa: E731
        assert strip(_metrics(tmp_path / "full")) == strip(_metrics(d))


@pytest.mark.sim
def test_sigterm_checkpoints_and_stops_then_resume_finishes(tmp_path):
    args = ["run", "--budget", "30", "--seed", "2", "--mu", "6", "--lambda", "3", "--checkpoint-every", "1000",
            "--no-progress", "--out", str(tmp_path / "r")]
    proc = subprocess.Popen(_cli(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (tmp_path / "r" / "metrics.jsonl").exists() or not (tmp_path / "r" / "metrics.jsonl").read_text():
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "resume with" in err and "Traceback" not in err
    state, _ = load_tree(tmp_path / "r" / "checkpoint.npz")  # written on the signal, not by the period
    assert 6 <= state["n_evaluated"] < 30
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["finished"] is False
    res = subprocess.run(_cli("run", "--resume", str(tmp_path / "r"), "--no-progress"), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["rollouts"] == 30


@pytest.mark.sim
def test_cli_run_refuses_existing_dir_and_bad_toml(tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "summary.json").write_text("{}")
    res = subprocess.run(_cli("run", "--out", str(tmp_path / "r"), "--budget", "6"), capture_output=True, text=True)
    assert res.returncode == 2 and "already holds a run" in res.stderr and "Traceback" not in res.stderr
    (tmp_path / "bad.toml").write_text("budget = = 3")
    res = subprocess.run(_cli("run", "--config", str(tmp_path / "bad.toml")), capture_output=True, text=True)
    assert res.returncode == 2 and "not valid TOML" in res.stderr
    (tmp_path / "c.toml").write_text('algo = "random"\nbudget = 12\n[params]\nmu = 6\nlambda_ = 3\n')
    res = subprocess.run(_cli("run", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "c"),
                              "--no-progress"), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    conf = json.loads((tmp_path / "c" / "config.json").read_text())["run"]
    assert conf["algo"] == "random" and conf["params"]["mu"] == 6 and conf["budget"] == 12
    # the eligibility convention is a [params] key, recorded in config.json; a bad one is one line
    (tmp_path / "m.toml").write_text('algo = "nsmbs"\nbudget = 6\n[params]\nmu = 6\nlambda_ = 3\n'
                                     'eligibility = "morel"\n')
    res = subprocess.run(_cli("run", "--config", str(tmp_path / "m.toml"), "--out", str(tmp_path / "m"),
                              "--no-progress"), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert json.loads((tmp_path / "m" / "config.json").read_text())["run"]["params"]["eligibility"] == "morel"
    res = subprocess.run(_cli("run", "--config", str(tmp_path / "m.toml"), "--out", str(tmp_path / "m2"),
                              "--set", "eligibility=nsmbs"), capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "unknown eligibility convention 'nsmbs'; choose one of 'qd_grasp', 'morel'" in res.stderr


def test_budget_smaller_than_initial_population_is_refused(tmp_path):
    with pytest.raises(E2RError, match="smaller than the initial population"):
        run(RunConfig(budget=5, params=SMALL), tmp_path / "r", progress=False, evaluate=toy_evaluate)


@pytest.mark.sim
@pytest.mark.parametrize("executor", ["process", "dask"])
def test_parallel_run_equals_serial_run(tmp_path, executor):
    """Real physics: the same run on 2 workers ends with the same state and repertoire as serially."""
    if executor == "dask":
        pytest.importorskip("dask.distributed")
    cfg = RunConfig(algo="e2r", budget=16, seed=5, params={"mu": 8, "lambda_": 4})
    a = run(cfg, tmp_path / "serial", progress=False, executor="serial")
    b = run(cfg, tmp_path / executor, progress=False, executor=executor, workers=2, chunk_size=1)
    assert b["executor"]["name"] == executor and b["executor"]["workers"] == 2
    sa, _ = load_tree(tmp_path / "serial" / "checkpoint.npz")
    sb, _ = load_tree(tmp_path / executor / "checkpoint.npz")

    def flat(d, p=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, p + k + "/")
            else:
                yield p + k, np.asarray(v)

    fa, fb = dict(flat(sa)), dict(flat(sb))
    assert fa.keys() == fb.keys()
    for k in fa:
        assert np.array_equal(fa[k], fb[k], equal_nan=fa[k].dtype.kind == "f"), k
    ra, rb = load_repertoire(tmp_path / "serial"), load_repertoire(tmp_path / executor)
    assert len(ra) == len(rb) and np.array_equal(ra.genome, rb.genome)


def test_qd_grasp_variants_are_set_like_other_parameters_and_recorded(tmp_path):
    """``--set`` (or a TOML ``params`` table) reaches the variants: the algorithm's (archive,
    tournament, impatience, b1 bounds) and the rollout's half-way time, which goes into the task's
    SimConfig. config.json records them in ``run.params`` (and ``task.sim.half_way``). Default runs
    keep the digest they had before the variants existed (values from e2r at 5ce9d18), so they
    resume; setting a variant changes it."""
    import argparse

    from e2r.cli import _run_config
    from e2r.runs.run import task_sim_config

    old = {"e2r": "71928c16583700bd", "nsmbs": "cc5a510830895da4", "ns": "c9a519d8c9abb915",
           "random": "866d0f3dfa2799c8"}
    for algo, digest in old.items():
        assert RunConfig(algo=algo).resolved().digest() == digest
    sets = ["archive_mode=\"novelty\"", "n_a=40", "archive_cap=25000", "tournament=0.15", "impatience=qd_grasp",
            "b1_bounds=[-0.35, 0.35, -0.05, 0.3, -0.2, 0.5]", "half_way=0.25"]
    ns = argparse.Namespace(config=None, set=sets, **{k: None for k in
                            ("robot", "object", "algo", "budget", "seed", "checkpoint_every", "init_genomes", "sim",
                             "mu", "lambda", "k", "n_a", "p_e", "g_i", "g_r", "sigma")})
    cfg = _run_config(ns)
    cfg = RunConfig(**{**cfg.to_dict(), "budget": 60, "params": {**cfg.params, "mu": 12, "lambda_": 6}})
    assert cfg.resolved().digest() != RunConfig(algo="e2r", params={"mu": 12, "lambda_": 6}).resolved().digest()
    assert task_sim_config(cfg.resolved()).half_way == 0.25
    run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate)
    conf = json.loads((tmp_path / "r" / "config.json").read_text())
    p = conf["run"]["params"]
    assert (p["archive_mode"], p["n_a"], p["archive_cap"], p["tournament"], p["impatience"], p["half_way"]) == (
        "novelty", 40, 25000, 0.15, "qd_grasp", 0.25)
    assert p["b1_bounds"] == [-0.35, 0.35, -0.05, 0.3, -0.2, 0.5]
    assert conf["task"]["sim"]["half_way"] == 0.25
    state, _ = load_tree(tmp_path / "r" / "checkpoint.npz")
    assert state["config"]["tournament"] == 0.15 and "half_way" not in state["config"]  # a task, not an algorithm, key
    dflt = RunConfig(algo="nsmbs", budget=30, params={"mu": 12, "lambda_": 6})
    run(dflt, tmp_path / "d", progress=False, evaluate=toy_evaluate)
    p = json.loads((tmp_path / "d" / "config.json").read_text())["run"]["params"]
    assert (p["archive_mode"], p["archive_cap"], p["tournament"], p["b1_bounds"], p["half_way"]) == (
        "random", 0, 0.0, [], 0.5)
    with pytest.raises(E2RError, match="half_way must be a number"):
        RunConfig(params={"half_way": "T/4"}).resolved()
