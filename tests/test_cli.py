"""The command line, run as a user would (real subprocesses)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


_KEEP = object()


def e2r(*args, check=True, env_assets=_KEEP):
    """Run the CLI; ``env_assets`` sets $E2R_ASSETS (None: unset it)."""
    env = dict(os.environ)
    if env_assets is None:
        env.pop("E2R_ASSETS", None)
    elif env_assets is not _KEEP:
        env["E2R_ASSETS"] = env_assets
    return subprocess.run([sys.executable, "-m", "e2r.cli", *args], capture_output=True, text=True, check=check, env=env)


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
        (["rollout", "--robot", "ur5", "--random", "1"], "unknown robot 'ur5'; available robots: baxter_2f, kuka_allegro, kuka_claw"),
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


def test_robots_list_shows_sources_and_model_files(tmp_path):
    rows = {line.split("\t")[0]: line for line in e2r("robots", env_assets=None).stdout.splitlines()}
    assert set(rows) >= {"kuka_claw", "baxter_2f", "kuka_allegro"}
    assert all("\tbuilt-in\tmodels: ok\t" in rows[n] for n in ("kuka_claw", "baxter_2f", "kuka_allegro"))
    objects = e2r("objects", env_assets=None).stdout
    ycb = [line for line in objects.splitlines() if line.split("\t")[0] in ("apple", "chips_can", "gelatin_box", "mug", "power_drill")]
    assert len(ycb) == 5 and all("\tbuilt-in\tmodels: ok\t" in line and "YCB" in line for line in ycb)
    assert "YCB Object and Model Set" in objects and "CC-BY-4.0" in objects  # the attribution is visible
    pack = tmp_path / "objects" / "big_mug"
    pack.mkdir(parents=True)
    (pack / "object.toml").write_text('model = "big_mug.urdf"\n')
    row = next(line for line in e2r("objects", "--assets", str(tmp_path)).stdout.splitlines() if line.startswith("big_mug"))
    assert f"\t{pack}\tmodels: missing {pack}/big_mug.urdf" in row


def test_broken_pack_is_one_line_naming_file_and_field(tmp_path):
    pack = tmp_path / "robots" / "bot"
    pack.mkdir(parents=True)
    (pack / "robot.toml").write_text('extends = "kuka_claw"\nee_link = "tip"\n')
    for args in (["robots", "--assets", str(tmp_path)], ["rollout", "--robot", "bot", "--assets", str(tmp_path), "--random", "1"]):
        res = e2r(*args, check=False)
        assert res.returncode == 2 and "Traceback" not in res.stderr and res.stderr.count("\n") == 1
        assert f"{pack / 'robot.toml'}: field 'ee_link' must be an integer" in res.stderr


def test_asset_models_without_a_folder_is_one_line(tmp_path):
    pack = tmp_path / "objects" / "far_mug"
    pack.mkdir(parents=True)
    (pack / "object.toml").write_text('root = "assets"\nmodel = "objects/far_mug/m.urdf"\n')
    res = e2r("rollout", "--object", "far_mug", "--random", "1", check=False, env_assets=str(tmp_path))
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert f"model file not found: looked for {tmp_path}/objects/far_mug/m.urdf" in res.stderr or \
        "far_mug" in res.stderr and "m.urdf" in res.stderr


@pytest.mark.sim
def test_rollout_of_a_stored_baxter_grasp_with_no_asset_folder(tmp_path):
    from pathlib import Path

    with np.load(Path(__file__).parent / "fixtures" / "baxter_2f_grasps.npz") as d:
        np.save(tmp_path / "g.npy", d["gelatin_box_success"][:1])
        t_touch = int(d["gelatin_box_t_touch"][0])
    res = e2r("rollout", "--robot", "baxter_2f", "--object", "gelatin_box", "--genomes", str(tmp_path / "g.npy"),
              env_assets=None)
    row = json.loads(res.stdout)
    assert row["success"] is True and row["t_touch"] == t_touch and res.stderr == ""


@pytest.mark.sim
def test_run_takes_the_asset_folder(tmp_path):
    # a user pack in --assets (it extends the built-in Baxter) and a built-in object, no other folder
    pack = tmp_path / "a" / "robots" / "slow_baxter"
    pack.mkdir(parents=True)
    (pack / "robot.toml").write_text('extends = "baxter_2f"\ngripper_max_velocity = 0.5\n')
    res = e2r("run", "--robot", "slow_baxter", "--object", "gelatin_box", "--assets", str(tmp_path / "a"), "--budget", "8",
              "--mu", "4", "--lambda", "4", "--out", str(tmp_path / "r"), "--no-progress", env_assets=None)
    assert json.loads(res.stdout)["rollouts"] == 8
    task = json.loads((tmp_path / "r" / "config.json").read_text())["task"]
    assert task["robot"]["name"] == "slow_baxter" and task["robot"]["gripper_max_velocity"] == 0.5
    assert task["object"]["root"].endswith("packs/objects/gelatin_box")


def test_descriptions_name_both_backends():
    import tomllib

    import e2r
    from e2r.cli import build_parser

    root = Path(__file__).resolve().parents[1]
    described = tomllib.loads((root / "pyproject.toml").read_text())["project"]["description"]
    for text in (build_parser().description, e2r.__doc__, described):
        assert "PyBullet or MuJoCo" in text, text
