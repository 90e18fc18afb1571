"""Bad input and I/O faults of ``e2r run`` / ``compare`` / ``replay`` / ``plot``: one line naming the
problem and the fix, no traceback, nothing left behind, and a checkpoint that survives a full disk.

The read-only and full-disk cases mount a tmpfs (they are skipped when not root or when mounting fails)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from e2r import E2RError, load_repertoire
from e2r.cli import main
from e2r.runs.run import RunConfig, run
from e2r.runs.storage import load_tree

sys.path.insert(0, str(Path(__file__).parent))
from test_run import toy_evaluate  # noqa: E402

SMALL = {"mu": 12, "lambda_": 6}


def one_line_error(capsys, argv: list[str], *needles: str, code: int = 2) -> str:
    """Run the CLI in-process; assert exit ``code`` and one stderr line holding every needle."""
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert err.startswith("e2r: ") and "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err


# ------------------------------------------------------------------------------ configuration


def test_toml_value_of_the_wrong_type(tmp_path, capsys):
    (tmp_path / "c.toml").write_text('budget = "100"\n')
    one_line_error(capsys, ["run", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "r")],
                   "c.toml", "budget must be an integer", "'100' (a string)")
    assert not (tmp_path / "r").exists()


def test_set_value_of_the_wrong_type(tmp_path, capsys):
    one_line_error(capsys, ["run", "--set", "sigma=abc", "--out", str(tmp_path / "r")],
                   "hyper-parameter sigma must be a number", "'abc'", "--set sigma=0.1")
    with pytest.raises(E2RError, match="mu must be an integer"):
        RunConfig(params={"mu": 2.5}).resolved()
    assert RunConfig(params={"sigma": 1}).resolved().params["sigma"] == 1  # an int is a number
    assert not (tmp_path / "r").exists()


def test_budget_message_names_mu_and_nothing_is_left(tmp_path, capsys):
    for budget in ("0", "50"):
        one_line_error(capsys, ["run", "--budget", budget, "--out", str(tmp_path / "r")],
                       f"budget {budget} is smaller than the initial population", "mu = 100")
    one_line_error(capsys, ["run", "--budget", "10", "--mu", "20", "--out", str(tmp_path / "r")], "mu = 20")
    assert not (tmp_path / "r").exists()  # no empty run.log either


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    from e2r import __version__

    assert capsys.readouterr().out.strip() == f"e2r {__version__}"


def test_non_run_folder_needs_force(tmp_path, capsys):
    d = tmp_path / "thesis"
    d.mkdir()
    (d / "chapter1.tex").write_text("keep me")
    one_line_error(capsys, ["run", "--out", str(d), "--budget", "12", "--mu", "12"],
                   "non-empty folder that is not an e2r run", "chapter1.tex", "--force")
    assert sorted(p.name for p in d.iterdir()) == ["chapter1.tex"]
    # with --force the run goes in, and the other files are kept
    run(RunConfig(budget=24, params=SMALL), d, force=True, progress=False, evaluate=toy_evaluate)
    assert (d / "chapter1.tex").read_text() == "keep me" and (d / "summary.json").exists()
    # an empty folder is fine
    (tmp_path / "empty").mkdir()
    run(RunConfig(budget=24, params=SMALL), tmp_path / "empty", progress=False, evaluate=toy_evaluate)


def test_second_interrupt_is_a_sentence():
    from e2r.runs.run import _Signals

    with _Signals("interrupted twice: stopped at once") as sig:
        sig._handle(2, None)
        with pytest.raises(KeyboardInterrupt, match="interrupted twice"):
            sig._handle(2, None)


# ------------------------------------------------------------------------------ genome and checkpoint files


@pytest.mark.parametrize("kind", ["strings", "text", "npz", "pickle"])
def test_bad_genome_files(tmp_path, capsys, kind):
    p = tmp_path / "g.npy"
    if kind == "strings":
        np.save(p, np.array([["a", "b"]]))
        needles = ("holds <U1 values", "not numbers")
    elif kind == "text":
        p.write_text("0.1 0.2 0.3\n")
        needles = ("not a .npy file", "numpy.save")
    elif kind == "npz":
        with open(p, "wb") as fh:
            np.savez(fh, g=np.zeros((1, 22)))
        needles = ("an .npz archive",)
    else:
        np.save(p, np.array([{"x": 1}], dtype=object), allow_pickle=True)
        needles = ("Python objects (pickled)",)
    err = one_line_error(capsys, ["rollout", "--genomes", str(p)], str(p), *needles)
    assert "allow_pickle" not in err


def test_non_npz_checkpoint(tmp_path, capsys):
    cfg = RunConfig(budget=24, params=SMALL)
    run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate)
    ck = tmp_path / "r" / "checkpoint.npz"
    ck.write_text("this is not a checkpoint\n")
    with pytest.raises(E2RError) as exc:
        run(cfg, tmp_path / "r", resume=True, progress=False, evaluate=toy_evaluate)
    assert "not an .npz archive" in str(exc.value) and "allow_pickle" not in str(exc.value)
    assert ck.read_text() == "this is not a checkpoint\n"  # left untouched
    np.save(tmp_path / "pickled.npy", np.array([{"x": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(E2RError) as exc:
        load_tree(tmp_path / "pickled.npy")
    assert "allow_pickle" not in str(exc.value)


def test_truncated_repertoire(tmp_path, capsys):
    run(RunConfig(budget=120, seed=3, params={**SMALL, "g_r": 2}), tmp_path / "r", progress=False,
        evaluate=toy_evaluate)
    rep = tmp_path / "r" / "repertoire.npz"
    data = rep.read_bytes()
    rep.write_bytes(data[: len(data) // 2])
    with pytest.raises(E2RError, match="truncated or damaged") as exc:
        load_repertoire(tmp_path / "r")
    assert "--resume" in str(exc.value)
    one_line_error(capsys, ["replay", str(tmp_path / "r")], "repertoire.npz is truncated or damaged")
    one_line_error(capsys, ["plot", str(tmp_path / "r")], "repertoire.npz is truncated or damaged")


# ------------------------------------------------------------------------------ file systems


def _mount_tmpfs(where: Path, options: str) -> None:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    where.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")


def _umount(where: Path) -> None:
    subprocess.run(["umount", str(where)], capture_output=True)


@pytest.fixture
def ro_mount(tmp_path):
    where = tmp_path / "ro"
    _mount_tmpfs(where, "ro")
    yield where
    _umount(where)


@pytest.fixture
def small_mount(tmp_path):
    where = tmp_path / "small"
    _mount_tmpfs(where, "size=1m")
    yield where
    _umount(where)


def test_out_on_a_read_only_file_system(ro_mount, capsys):
    one_line_error(capsys, ["run", "--out", str(ro_mount / "x"), "--budget", "12", "--mu", "12"],
                   f"cannot write the run directory {ro_mount / 'x'}", "Read-only file system", "another --out")
    assert list(ro_mount.iterdir()) == []


def test_out_that_cannot_be_created(capsys):
    one_line_error(capsys, ["run", "--out", "/proc/nope", "--budget", "12", "--mu", "12"],
                   "cannot write the run directory /proc/nope", "another --out")


def test_full_disk_keeps_the_previous_checkpoint(small_mount):
    d = small_mount / "r"
    cfg = RunConfig(budget=400, seed=1, checkpoint_every=1, params={"mu": 200, "lambda_": 50})
    run(cfg, d, progress=False, evaluate=toy_evaluate, stop_after=2)
    before = (d / "checkpoint.npz").read_bytes()
    st = os.statvfs(small_mount)
    with open(small_mount / "filler", "wb") as fh:  # leave less room than a checkpoint takes
        fh.write(b"\0" * max(0, st.f_bavail * st.f_frsize - len(before) // 4))
    with pytest.raises(E2RError) as exc:
        run(cfg, d, resume=True, progress=False, evaluate=toy_evaluate)
    msg = str(exc.value)
    assert "the disk is full" in msg and "previous checkpoint" in msg and "is intact" in msg
    assert "generation 1, 250 rollouts" in msg and f"--resume {d}" in msg and "\n" not in msg
    assert (d / "checkpoint.npz").read_bytes() == before
    assert not list(d.glob("*.tmp"))
    (small_mount / "filler").unlink()  # room again: the resume finishes and equals an uninterrupted run
    s = run(cfg, d, resume=True, progress=False, evaluate=toy_evaluate)
    assert s["finished"] and s["rollouts"] == 400


# ------------------------------------------------------------------------------ executors (issue 32)


@pytest.mark.parametrize("size", ["-1", "0"])
def test_chunk_size_below_one_is_refused_and_nothing_is_left(tmp_path, capsys, size):
    d = tmp_path / "r"
    one_line_error(capsys, ["run", "--executor", "process", "--workers", "2", "--chunk-size", size, "--out", str(d),
                            "--budget", "12", "--mu", "12"], f"--chunk-size must be >= 1 genome per work message, got {size}")
    assert not d.exists()
    from e2r.runs.executors import make_executor

    with pytest.raises(E2RError, match="--chunk-size must be >= 1"):  # the Python API, before any task is touched
        make_executor(None, "process", 2, chunk_size=int(size))
    with pytest.raises(E2RError, match="--chunk-size must be >= 1"):
        run(RunConfig(budget=24, params=SMALL), d, progress=False, chunk_size=int(size))
    one_line_error(capsys, ["robustness", str(d), "--chunk-size", size], "--chunk-size must be >= 1")
    assert not d.exists()


def test_executor_returning_fewer_outcomes_is_an_error_not_a_finished_run(tmp_path):
    d = tmp_path / "r"
    calls = []

    def short(genomes):  # the second generation loses its last genome
        calls.append(len(genomes))
        return toy_evaluate(genomes if len(calls) < 2 else genomes[:-1])

    with pytest.raises(E2RError, match="returned 5 outcome\\(s\\) for the 6 genomes of generation 1") as exc:
        run(RunConfig(budget=48, params=SMALL), d, progress=False, evaluate=short)
    assert f"--resume {d}" in str(exc.value)
    assert not (d / "summary.json").exists()
    _, meta = load_tree(d / "checkpoint.npz")  # generation 0 is kept
    assert meta["rollouts"] == 12
    s = run(RunConfig(budget=48, params=SMALL), d, resume=True, progress=False, evaluate=toy_evaluate)
    assert s["finished"] and s["rollouts"] == 48


@pytest.mark.parametrize("how", ["no_dask", "bad_scheduler"])
def test_executor_that_cannot_start_leaves_nothing(tmp_path, capsys, monkeypatch, how):
    d = tmp_path / "r"
    argv = ["run", "--out", str(d), "--budget", "12", "--mu", "12", "--no-progress"]
    if how == "no_dask":
        for mod in ("dask", "dask.distributed"):
            monkeypatch.setitem(sys.modules, mod, None)  # as when the dask extra is not installed
        argv += ["--executor", "dask", "--workers", "2"]
        needle = "pip install 'e2r[dask]'"
    else:
        pytest.importorskip("dask.distributed")
        argv += ["--scheduler", "nonsense://127.0.0.1:1"]
        needle = "is not a Dask scheduler address"
    for _ in range(2):  # the same command again gets the same line, not "already holds a run"
        one_line_error(capsys, argv, needle)
        assert not d.exists()


# ------------------------------------------------------------------------------ messages (issue 32)


def test_a_negative_seed_is_named(tmp_path, capsys):
    one_line_error(capsys, ["run", "--seed", "-1", "--out", str(tmp_path / "r")],
                   "seed must be a non-negative integer, got -1")
    (tmp_path / "c.toml").write_text("seed = -3\n")
    one_line_error(capsys, ["run", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "r")], "got -3")
    one_line_error(capsys, ["rollout", "--random", "1", "--seed", "-1"], "--seed must be a non-negative integer")
    one_line_error(capsys, ["robustness", str(tmp_path), "--seed", "-2"], "--seed must be a non-negative integer",
                   "got -2")
    assert not (tmp_path / "r").exists()


def test_toml_errors_keep_the_line_number(tmp_path, capsys):
    (tmp_path / "c.toml").write_text("seed = 1\nbudget = \n")
    one_line_error(capsys, ["run", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "r")],
                   "is not valid TOML", "line 2")


def test_resume_of_a_folder_that_does_not_exist(tmp_path, capsys):
    one_line_error(capsys, ["run", "--resume", str(tmp_path / "nonexist")], "nothing to resume",
                   f"there is no folder {tmp_path / 'nonexist'}")


def test_a_corrupt_repertoire_json_points_to_resume_which_repairs_it(tmp_path):
    cfg = RunConfig(budget=48, params=SMALL)
    d = tmp_path / "r"
    run(cfg, d, progress=False, evaluate=toy_evaluate)
    good = (d / "repertoire.json").read_bytes()
    (d / "repertoire.json").write_text("{not json")
    with pytest.raises(E2RError, match="repertoire.json is corrupt") as exc:
        load_repertoire(d)
    assert f"e2r run --resume {d}" in str(exc.value) and "--force" not in str(exc.value)
    run(cfg, d, resume=True, progress=False, evaluate=toy_evaluate)
    assert (d / "repertoire.json").read_bytes() == good


def test_a_damaged_checkpoint_in_a_campaign_points_to_compare(tmp_path, monkeypatch):
    from e2r.runs.run import CAMPAIGN_ENV

    cfg = RunConfig(budget=24, params=SMALL)
    run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate)
    (tmp_path / "r" / "checkpoint.npz").write_text("damaged")
    with pytest.raises(E2RError, match="move it away and use --force to start over"):
        run(cfg, tmp_path / "r", resume=True, progress=False, evaluate=toy_evaluate)
    monkeypatch.setenv(CAMPAIGN_ENV, str(tmp_path))  # as e2r compare runs its cells
    with pytest.raises(E2RError, match="run the same e2r compare command again") as exc:
        run(cfg, tmp_path / "r", resume=True, progress=False, evaluate=toy_evaluate)
    assert "--force" not in str(exc.value)


def test_resume_with_a_spent_budget_says_so(tmp_path, capsys):
    d = tmp_path / "r"
    run(RunConfig(budget=48, params=SMALL), d, progress=False, evaluate=toy_evaluate)
    assert main(["run", "--resume", str(d), "--budget", "24", "--no-progress"]) == 0  # no rollout: no simulator
    cap = capsys.readouterr()
    assert json.loads(cap.out)["rollouts"] == 48
    err = cap.err.strip()
    assert err.count("\n") == 0 and f"{d} already holds 48 rollouts" in err and "a budget of 24" in err, err
    assert "nothing was simulated" in err and "larger --budget" in err


def test_a_run_without_success_says_no_success_in_its_log(tmp_path):
    def never(genomes):
        g = genomes.copy()
        g[:, 1] = -1.0
        return toy_evaluate(g)

    run(RunConfig(budget=24, params=SMALL), tmp_path / "r", progress=False, evaluate=never, log_file=True)
    last = (tmp_path / "r" / "run.log").read_text().strip().splitlines()[-1]
    assert "finished: 24 rollouts, successes 0, no success," in last and "rollout none" not in last


def test_a_run_without_success_ends_with_a_hint(tmp_path, capsys):
    def never(genomes):
        g = genomes.copy()
        g[:, 1] = -1.0  # toy_evaluate: no success
        return toy_evaluate(g)

    d = tmp_path / "r"
    run(RunConfig(budget=24, params=SMALL), d, progress=False, evaluate=never)
    assert main(["run", "--resume", str(d), "--no-progress"]) == 0  # its budget is spent: no simulator
    err = capsys.readouterr().err.strip().splitlines()
    hint = [line for line in err if "no successful grasp" in line]
    assert len(hint) == 1 and hint[0].startswith("e2r: note: no successful grasp in 24 rollouts"), err
    assert f"e2r run --resume {d} --budget N" in hint[0] and "--seed" in hint[0]
    assert "e2r rollout --robot kuka_claw --object pb_mug --random 5" in hint[0]
