"""e2r compare on real (tiny) runs: every cell runs once, finished runs are kept, a failed run
is reported and the others still finish, and the report lists every cell."""

from __future__ import annotations

import json

import pytest

from e2r.runs.campaign import Campaign, run_campaign, run_dir, run_state
from e2r.cli import main
from e2r.errors import E2RError

pytestmark = pytest.mark.sim

TINY = {"mu": 4, "lambda_": 4}


def _counts(result: dict) -> dict:
    return {k: result[k] for k in ("done", "ran", "failed")}


def test_campaign_runs_keeps_and_resumes(tmp_path):
    c = Campaign(robots=["kuka_claw"], objects=["pb_mug"], algos=["e2r", "random"], seeds=[0, 1], budget=8,
                 params=TINY, run_args=["--workers", "1"])
    assert _counts(run_campaign(c, tmp_path, jobs=2, progress=False)) == {"done": 0, "ran": 4, "failed": 0}
    for robot, obj, algo, seed in c.cells():
        d = run_dir(tmp_path, robot, obj, algo, seed)
        s = json.loads((d / "summary.json").read_text())
        assert s["finished"] and s["rollouts"] == 8 and (s["algo"], s["seed"]) == (algo, seed)
    again = _counts(run_campaign(c, tmp_path, jobs=2, progress=False))
    assert again == {"done": 4, "ran": 0, "failed": 0}  # nothing re-run
    # a larger budget resumes every run from its checkpoint (same config digest)
    c.budget = 12
    d = run_dir(tmp_path, "kuka_claw", "pb_mug", "e2r", 0)
    assert run_state(d, 12) == "resume"
    assert _counts(run_campaign(c, tmp_path, jobs=2, progress=False)) == {"done": 0, "ran": 4, "failed": 0}
    assert json.loads((d / "summary.json").read_text())["rollouts"] == 12
    lines = (d / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["rollouts"] for x in lines] == [4, 8, 12]
    assert "approach_coverage" in json.loads(lines[-1]) and "grasp_coverage" in json.loads(lines[-1])


def test_failed_run_is_reported_and_others_finish(tmp_path):
    c = Campaign(robots=["no_such_robot", "kuka_claw"], objects=["pb_mug"], algos=["random"], seeds=[0], budget=8,
                 params=TINY, run_args=["--workers", "1"])
    assert _counts(run_campaign(c, tmp_path, jobs=1, progress=False)) == {"done": 0, "ran": 1, "failed": 1}
    err = run_dir(tmp_path, "no_such_robot", "pb_mug", "random", 0) / "stderr.log"
    assert "e2r: error:" in err.read_text() and "no_such_robot" in err.read_text()
    assert run_state(run_dir(tmp_path, "kuka_claw", "pb_mug", "random", 0), 8) == "done"


def test_compare_cli_bad_input(tmp_path, capsys):
    assert main(["compare", "--robots", "no_such_robot", "--out", str(tmp_path / "c"), "--no-progress"]) == 2
    assert "no_such_robot" in capsys.readouterr().err
    assert main(["compare", "--seeds", "0", "--out", str(tmp_path / "c"), "--no-progress"]) == 2
    for flag, msg in (("--jobs", "--jobs must be >= 1 run at once, got 0"), ("--workers", "--workers must be >= 1")):
        assert main(["compare", flag, "0", "--algos", "random", "--seeds", "1", "--budget", "4", "--set", "mu=4",
                     "--set", "lambda_=4", "--out", str(tmp_path / "c"), "--no-progress", "--no-report"]) == 2
        assert msg in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
    with pytest.raises(E2RError, match="unknown algorithm"):
        Campaign(robots=["kuka_claw"], objects=["pb_mug"], algos=["cma"], seeds=[0], budget=10)
    assert main(["compare", "--report-only", "--out", str(tmp_path / "none")]) == 2
    assert "not a campaign directory" in capsys.readouterr().err


def test_compare_cli_end_to_end_writes_the_report(tmp_path, capsys):
    out = tmp_path / "c"
    args = ["compare", "--algos", "e2r", "random", "--seeds", "2", "--budget", "8", "--set", "mu=4", "--set",
            "lambda_=4", "--jobs", "2", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert '"ran": 4' in printed and (out / "report.md").exists() and (out / "runs.csv").exists()
    report = json.loads((out / "report.json").read_text())
    assert len(report["runs"]) == 4


def test_compare_validates_every_cell_before_starting(tmp_path, capsys):
    out = tmp_path / "c2"
    assert main(["compare", "--robots", "kuka_claw", "--objects", "pb_mug", "--algos", "e2r", "--seeds", "1",
                 "--budget", "50", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "nothing was started" in err and "kuka_claw/pb_mug/e2r/s0" in err
    assert "mu = 100" in err and not out.exists()
    assert main(["compare", "--algos", "ns", "--seeds", "1", "--budget", "8", "--set", "mu=4", "--set", "p_e=0.3",
                 "--out", str(out), "--no-progress"]) == 2
    assert "unknown hyper-parameter(s) ['p_e'] for ns" in capsys.readouterr().err and not out.exists()


def test_compare_exits_non_zero_and_reports_failed_runs(tmp_path, capsys):
    out = tmp_path / "c"
    args = ["compare", "--algos", "random", "--seeds", "2", "--budget", "8", "--set", "mu=4", "--set", "lambda_=4",
            "--out", str(out), "--no-progress"]
    d = run_dir(out, "kuka_claw", "pb_mug", "random", 1)  # this run will fail on its unreadable checkpoint
    d.mkdir(parents=True)
    from e2r.runs.run import RunConfig

    cfg = RunConfig(algo="random", budget=8, seed=1, params={"mu": 4, "lambda_": 4}).resolved()
    (d / "config.json").write_text(json.dumps({"run": cfg.to_dict()}))
    (d / "checkpoint.npz").write_text("not a checkpoint")
    assert main(args) == 1
    captured = capsys.readouterr()
    assert '"failed": 1' in captured.out
    assert "run kuka_claw/pb_mug/random/s1 failed:" in captured.err and "not an .npz archive" in captured.err
    assert "1 of 2 run(s) failed" in captured.err
    failed = json.loads((d / "failed.json").read_text())
    assert failed["exit"] == 2 and "not an .npz archive" in failed["reason"]
    assert "run the same e2r compare command again" in failed["reason"] and "--force" not in failed["reason"]
    report = (out / "report.md").read_text()
    assert "## Missing runs" in report and "failed (exit 2)" in report and "not an .npz archive" in report
    assert "not run yet" not in report
    (d / "checkpoint.npz").unlink()  # fixed: the same command retries it and the failure is gone
    (d / "config.json").unlink()
    assert main(args) == 0
    assert not (d / "failed.json").exists() and "## Missing runs" not in (out / "report.md").read_text()


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_to_compare_alone_checkpoints_its_running_runs(tmp_path, sig):
    """kill -INT / -TERM of the compare process only (a scheduler, a script): its running `e2r run`
    children get one SIGINT, checkpoint and stop; the compare exits 130 and nothing keeps running."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "c"
    # SIGINT at its default: a shell's background job (CI) inherits it ignored, and Python then
    # never raises KeyboardInterrupt
    proc = subprocess.Popen([sys.executable, "-m", "e2r.cli", "compare", "--algos", "random", "--seeds", "2",
                             "--budget", "100000", "--set", "mu=4", "--set", "lambda_=4", "--jobs", "2",
                             "--no-progress", "--no-report", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    runs = [run_dir(out, "kuka_claw", "pb_mug", "random", s) for s in (0, 1)]
    try:
        deadline = time.time() + 300
        while not all((d / "metrics.jsonl").exists() and len((d / "metrics.jsonl").read_text().splitlines()) >= 2
                      for d in runs):
            assert proc.poll() is None, proc.stderr.read()
            assert time.time() < deadline, "the runs did not start"
            time.sleep(0.05)
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=120)
        alive = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.strip()
    finally:  # never leave a 100,000-rollout campaign running, whatever failed
        if proc.poll() is None:
            proc.kill()
        subprocess.run(["pkill", "-9", "-f", str(out)], capture_output=True)
    assert alive == "", "a run kept running after the compare stopped"
    assert proc.returncode == 130, err
    assert "interrupted; finished runs are kept and the others checkpointed" in err and "Traceback" not in err
    for d in runs:
        log = (d / "stderr.log").read_text()
        assert "finishing this generation, checkpointing and stopping" in log
        assert "interrupted twice" not in log  # one signal each, not two
        summary = json.loads((d / "summary.json").read_text())
        assert (d / "checkpoint.npz").exists() and not summary["finished"] and summary["rollouts"] < 100000


def test_compare_refuses_what_e2r_run_refuses_and_leaves_nothing(tmp_path, capsys):
    """A folder holding other files than a campaign's, a cell folder holding a stray file, a file at a cell
    path: one line each, nothing written (no campaign.json); --force runs into the stray cell folder."""
    from e2r.runs.storage import write_json

    argv = ["compare", "--robots", "kuka_claw", "--objects", "pb_mug", "--algos", "random", "--seeds", "1",
            "--budget", "4", "--set", "mu=4", "--set", "lambda_=4", "--workers", "1", "--no-progress", "--no-report"]

    def refused(out, *needles):
        assert main([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "Traceback" not in err, err
        for n in needles:
            assert n in err, (n, err)

    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "chapter1.tex").write_text("keep me")
    refused(thesis, "non-empty folder that is not an e2r campaign", "chapter1.tex", "--force")
    assert sorted(p.name for p in thesis.iterdir()) == ["chapter1.tex"]
    c = Campaign(robots=["kuka_claw"], objects=["pb_mug"], algos=["random"], seeds=[0], budget=4,
                 params={"mu": 4, "lambda_": 4}, run_args=["--workers", "1"])
    out = tmp_path / "c"
    cell = run_dir(out, "kuka_claw", "pb_mug", "random", 0)
    cell.mkdir(parents=True)
    write_json(out / "campaign.json", c.to_dict())
    before = (out / "campaign.json").read_bytes()
    (cell / "notes.txt").write_text("mine")
    refused(out, "holds files that are not e2r's (notes.txt)", "--force")
    assert sorted(p.name for p in cell.iterdir()) == ["notes.txt"]
    (cell / "notes.txt").unlink()
    cell.rmdir()
    cell.parent.rmdir()
    cell.parent.write_text("a file where a folder goes")
    refused(out, f"{cell.parent} is a file where the campaign puts the run kuka_claw/pb_mug/random/s0")
    assert (out / "campaign.json").read_bytes() == before
    fresh = tmp_path / "fresh"
    (fresh / "runs" / "kuka_claw").mkdir(parents=True)
    (fresh / "runs" / "kuka_claw" / "pb_mug").write_text("x")
    with pytest.raises(E2RError, match="is a file where the campaign puts"):
        run_campaign(c, fresh, progress=False, force=True)  # even with --force
    assert not (fresh / "campaign.json").exists()
    # --force: the run goes into the cell folder, the stray file is kept
    cell.parent.unlink()
    cell.mkdir(parents=True)
    (cell / "notes.txt").write_text("mine")
    assert _counts(run_campaign(c, out, progress=False, force=True)) == {"done": 0, "ran": 1, "failed": 0}
    assert (cell / "notes.txt").read_text() == "mine" and (cell / "summary.json").exists()
