"""The assets digest: a hash of every model file a world loads, recorded with every run; runs made
with other model files are never mixed (resume, compare)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import e2r
from e2r import E2RError
from e2r.runs.campaign import _check_system
from e2r.outcome import apply_eligibility, empty_outcomes
from e2r.runs.run import RunConfig, run


def toy_evaluate(genomes: np.ndarray):
    """Deterministic synthetic outcomes (the digest is about files, not physics)."""
    out = empty_outcomes(len(genomes), 8)
    out.valid[:] = True
    out.touched[:] = genomes[:, 0] > 0.0
    out.t_touch[:] = np.where(out.touched, 3, -1)
    for name in ("b1", "b2", "b4"):
        getattr(out, name)[:] = genomes[:, :3]
    for name in ("b3", "b5"):
        q = genomes[:, 3:7] + 1e-3
        getattr(out, name)[:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    out.ee_path[:] = genomes[:, None, :3]
    return apply_eligibility(out)


def pb_mug_copy(folder: Path, edit: bool) -> Path:
    """An asset folder with a user pack named pb_mug (overriding the built-in) whose files are
    pybullet_data's mug, the collision mesh edited by one comment line when ``edit``."""
    import pybullet_data

    pack = folder / "objects" / "pb_mug"
    pack.mkdir(parents=True)
    src = Path(pybullet_data.getDataPath()) / "objects"
    for name in ("mug.urdf", "mug.obj", "mug_col.obj"):
        shutil.copyfile(src / name, pack / name)
    if edit:
        with open(pack / "mug_col.obj", "a") as fh:
            fh.write("# edited\n")
    (pack / "object.toml").write_text('model = "mug.urdf"\nmass = 0.2\nlateral_friction = 1.0\n'
                                      'spinning_friction = 0.001\nrolling_friction = 0.0001\n')
    return folder


def test_digest_is_of_file_contents_not_of_their_place(tmp_path):
    builtin = e2r.make_task("kuka_claw", "pb_mug").assets_digest()
    same = e2r.make_task("kuka_claw", "pb_mug", assets=pb_mug_copy(tmp_path / "a", edit=False)).assets_digest()
    edited = e2r.make_task("kuka_claw", "pb_mug", assets=pb_mug_copy(tmp_path / "b", edit=True)).assets_digest()
    assert same == builtin and edited != builtin and len(builtin) == 16
    # every pair has its own digest (robot files and object files both count)
    digests = {e2r.make_task(r, o).assets_digest() for r in ("kuka_claw", "baxter_2f") for o in ("pb_mug", "mug")}
    assert len(digests) == 4


def test_runs_record_the_digest_and_resume_refuses_other_files(tmp_path, monkeypatch):
    monkeypatch.delenv("E2R_ASSETS", raising=False)
    cfg = RunConfig(budget=48, params={"mu": 12, "lambda_": 6, "g_r": 2})
    run(cfg, tmp_path / "r", progress=False, evaluate=toy_evaluate, stop_after=1)
    digest = e2r.make_task("kuka_claw", "pb_mug").assets_digest()
    assert json.loads((tmp_path / "r" / "config.json").read_text())["task"]["assets_digest"] == digest
    metrics = (tmp_path / "r" / "metrics.jsonl").read_text()
    monkeypatch.setenv("E2R_ASSETS", str(pb_mug_copy(tmp_path / "edited", edit=True)))
    other = e2r.make_task("kuka_claw", "pb_mug").assets_digest()
    with pytest.raises(E2RError, match=f"was run with assets digest {digest} but kuka_claw \\+ pb_mug load model files "
                                       f"with digest {other} now .*start a new run in another DIR"):
        run(cfg, tmp_path / "r", resume=True, progress=False, evaluate=toy_evaluate)
    assert (tmp_path / "r" / "metrics.jsonl").read_text() == metrics  # nothing computed is lost
    monkeypatch.delenv("E2R_ASSETS")
    summary = run(cfg, tmp_path / "r", resume=True, progress=False, evaluate=toy_evaluate)
    assert summary["assets_digest"] == digest
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["assets_digest"] == digest
    # e2r compare's check of a kept run: the same line names both digests
    monkeypatch.setenv("E2R_ASSETS", str(tmp_path / "edited"))
    with pytest.raises(E2RError, match=f"assets digest {digest} but kuka_claw \\+ pb_mug load model files with digest {other}"):
        _check_system(tmp_path / "r", "kuka_claw", "pb_mug", "pybullet", {})
    monkeypatch.delenv("E2R_ASSETS")
    _check_system(tmp_path / "r", "kuka_claw", "pb_mug", "pybullet", {})  # same files: accepted
