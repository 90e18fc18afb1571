"""The command line, run as a user would (real subprocesses)."""

import json
import subprocess
import sys

import numpy as np
import pytest


def e2r(*args, check=True):
    return subprocess.run([sys.executable, "-m", "e2r.cli", *args], capture_output=True, text=True, check=check)


def test_robots_and_objects_list_the_defaults():
    assert "kuka_claw" in e2r("robots").stdout
    assert "pb_mug" in e2r("objects").stdout


@pytest.mark.sim
def test_rollout_random_prints_one_json_line_per_rollout():
    res = e2r("rollout", "--random", "2", "--seed", "1")
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 2 and res.stderr == ""
    rows = [json.loads(line) for line in lines]
    for row in rows:
        assert set(row) >= {"valid", "success", "touched", "t_touch", "b1", "b2", "b3", "b4", "b5"}
    assert rows == [json.loads(line) for line in e2r("rollout", "--random", "2", "--seed", "1").stdout.splitlines()]


@pytest.mark.sim
def test_rollout_of_stored_genomes(claw_genomes, tmp_path):
    np.save(tmp_path / "g.npy", claw_genomes["success"][:1])
    row = json.loads(e2r("rollout", "--genomes", str(tmp_path / "g.npy")).stdout)
    assert row["success"] is True and row["t_touch"] == int(claw_genomes["success_t_touch"][0])


@pytest.mark.parametrize(
    "args, message",
    [
        (["rollout", "--robot", "ur5", "--random", "1"], "unknown robot 'ur5'; available robots: kuka_claw"),
        (["rollout", "--object", "banana", "--random", "1"], "unknown object 'banana'"),
        (["rollout", "--genomes", "/nonexistent.npy"], "genome file not found"),
    ],
)
def test_user_errors_are_one_line_without_traceback(args, message):
    res = e2r(*args, check=False)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and message in res.stderr
    assert "Traceback" not in res.stderr


def test_wrong_genome_shape_from_file(tmp_path):
    np.save(tmp_path / "g.npy", np.zeros((2, 3)))
    res = e2r("rollout", "--genomes", str(tmp_path / "g.npy"), check=False)
    assert res.returncode == 2 and "(n, 22)" in res.stderr and "Traceback" not in res.stderr
    (tmp_path / "junk.npy").write_bytes(b"not numpy")
    res = e2r("rollout", "--genomes", str(tmp_path / "junk.npy"), check=False)
    assert res.returncode == 2 and "cannot read" in res.stderr and "Traceback" not in res.stderr
