"""``e2r audit``: what carries each success, how deep the fingers sink, whether it survives 3 s more,
a wrist shake and the gripper opening, and what the other backend makes of it; in the report."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from e2r import make_task
from e2r.analysis import report
from e2r.analysis.audit import _reason, audit, shake_period, totals
from e2r.core.archive import SuccessArchive
from e2r.errors import E2RError
from e2r.outcome import empty_outcomes
from e2r.runs.campaign import Campaign, run_dir
from e2r.runs.repertoire import save_repertoire

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _outcome(**kw):
    out = empty_outcomes(1, 8)
    out.valid[0], out.touched[0] = True, True
    for k, v in kw.items():
        getattr(out, k)[0] = v
    return out


def test_reasons_by_hand():
    held = {"supported": False, "lifted": True, "hand_only": True, "touch": True, "held": True}
    assert _reason(_outcome(success=True), held) == "ok"
    assert _reason(_outcome(valid=False, self_collision=True), None) == "self-collision"
    assert _reason(_outcome(valid=False, self_collision=True), None, [(-1, 5), (0, 6)]) == "self-collision -1-5 0-6"
    assert _reason(_outcome(touched=False), None) == "never touched"
    assert _reason(_outcome(), {**held, "supported": True, "held": False}) == "not lifted"
    assert _reason(_outcome(), {**held, "lifted": False, "held": False}) == "not lifted"
    assert _reason(_outcome(), {**held, "hand_only": False, "held": False}) == "carried by something else"
    assert _reason(_outcome(), held) == "dropped during the hold"  # held at T, not a success: lost in the hold


def test_shake_period_reaches_the_wrist_velocity_limit():
    from e2r.assets.registry import get_robot

    baxter = get_robot("baxter_2f")  # wrist limits 0.52 rad/s: 2 pi 0.2 / 0.52 = 2.4166 s
    assert shake_period(baxter) == pytest.approx(2 * np.pi * 0.2 / 0.52)


def _mujoco_run(d: Path, genomes: np.ndarray) -> Path:
    """A MuJoCo run directory of baxter_2f + gelatin_box holding ``genomes`` as its successes."""
    task = make_task("baxter_2f", "gelatin_box", backend="mujoco")
    out = task.evaluate(genomes)
    out.success[:] = True  # stored as successes, whatever they are: the audit says what they are
    d.mkdir(parents=True)
    arch = SuccessArchive(genomes.shape[1])
    arch.add(genomes, out, np.arange(len(genomes)), np.zeros(len(genomes), np.int64))
    run = {"robot": "baxter_2f", "object": "gelatin_box", "algo": "e2r", "seed": 0, "sim": "mujoco"}
    (d / "config.json").write_text(json.dumps({"run": run, "task": task.describe()}))
    save_repertoire(d, arch, meta={**run, "genome_dim": task.genome_dim, "episode_steps": task.episode_steps})
    task.close()
    return d


@pytest.fixture(scope="module")
def audited(tmp_path_factory):
    with np.load(FIXTURES / "baxter_2f_grasps_mujoco.npz") as f:
        grasps = f["gelatin_box_success"]
    miss = np.zeros((1, grasps.shape[1]))  # the initial pose held still: never touches the box
    d = _mujoco_run(tmp_path_factory.mktemp("audit") / "run", np.concatenate([grasps, miss]))
    doc = audit(d, sim="pybullet")
    return d, doc


def test_audit_rows_of_stored_grasps_and_a_miss(audited):
    d, doc = audited
    rows = doc["rows"]
    assert [r["grasp"] for r in rows] == [0, 1, 2, 3]
    for r in rows[:3]:  # the stored MuJoCo grasps: held by the fingers alone, a still squeeze
        assert r["reproduced"] and r["reason"] == "ok" and r["lift_mm"] > 20.0
        assert set(map(int, r["links"].split())) <= {7, 8} and r["carried"] == pytest.approx(1.0, abs=0.05)
        assert r["frozen"] and r["kind"] == "squeeze"
        assert 0.0 <= r["pen_p95_mm"] <= r["pen_max_mm"] < 13.0
        assert r["flicker"] >= 0 and r["spin_max"] >= 0.0
        assert isinstance(r["shake"], bool) and isinstance(r["other"], bool)
    miss = rows[3]
    assert not miss["reproduced"] and miss["reason"] == "never touched"
    assert miss["other"] is False and miss["other_reason"] == "never touched"
    t = doc["totals"]
    assert (t["audited"], t["reproduced"], t["reasons"]) == (4, 3, {"never touched": 1, "ok": 3})
    assert t["frozen"] == 3 and t["squeeze"] == 3 and t["hook_support"] == 0
    assert t["other_reasons"]["never touched"] == 1
    assert doc["other_backend"] == "pybullet" and doc["system"]["success_rule"] == 2
    with open(d / "audit.csv") as fh:
        got = list(csv.DictReader(fh))
    assert [g["reason"] for g in got] == ["ok", "ok", "ok", "never touched"]
    assert json.loads((d / "audit.json").read_text())["totals"] == t


def test_audit_refuses_to_overwrite_and_samples(audited):
    d, _ = audited
    with pytest.raises(E2RError, match="audit.json exists; pass --force"):
        audit(d)
    doc = audit(d, sample=2, seed=1, sim="none", force=True)
    assert len(doc["rows"]) == 2 and doc["other_backend"] is None and doc["rows"][0]["other"] is None
    assert doc["rows"] == audit(d, sample=2, seed=1, sim="none", force=True)["rows"]  # seeded: the same sample


def e2r_cli(*args):
    return subprocess.run([sys.executable, "-m", "e2r.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args, needle", [
    (["audit", "/nonexistent/run"], "run directory not found"),
    (["audit", "RUN", "--sample", "0"], "--sample N needs N >= 1"),
    (["audit", "RUN", "--sim", "bogus", "--force"], "unknown physics backend 'bogus'"),
])
def test_bad_input_is_one_line(audited, args, needle):
    d, _ = audited
    res = e2r_cli(*[str(d) if a == "RUN" else a for a in args])
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], res.stderr


def test_totals_in_the_campaign_report(tmp_path):
    from test_report import BUDGET, GEOM, OBJ, ROBOT, e2r_successes, write_run

    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["e2r"], seeds=[0, 1], budget=BUDGET)
    (tmp_path / "campaign.json").write_text(json.dumps(c.to_dict()))
    rows = {0: [dict(reproduced=True, reason="ok", frozen=True, shake=False, kind="squeeze", pen_max_mm=6.0,
                     spin_max=0.1, other=True, other_reason="ok", carried=1.0, flicker=0, pen_p95_mm=5.5)] * 2
            + [dict(reproduced=False, reason="carried by something else", frozen=False, shake=False, kind="",
                    pen_max_mm=None, spin_max=None, other=False, other_reason="not lifted", carried=None,
                    flicker=None, pen_p95_mm=None)],
            1: [dict(reproduced=True, reason="ok", frozen=False, shake=True, kind="hook/support", pen_max_mm=1.0,
                     spin_max=3.0, other=False, other_reason="dropped during the hold", carried=1.0, flicker=5,
                     pen_p95_mm=0.5)]}
    for s in c.seeds:
        d = run_dir(tmp_path, ROBOT, OBJ, "e2r", s)
        write_run(d, "e2r", s, e2r_successes(s))
        (d / "audit.json").write_text(json.dumps({"format": "e2r.audit/1", "other_backend": "mujoco",
                                                  "totals": totals(rows[s]), "rows": rows[s]}))
    report.write_report(tmp_path, geometry=GEOM)
    a = json.loads((tmp_path / "report.json").read_text())["cells"][0]["audit"]
    # by hand: 4 audited, 3 reproduced, 2 frozen, 1 shake, 2 squeezes, 2 deeper than 5 mm, 1 spin > 2, 2 on mujoco
    assert {k: a[k] for k in report.AUDIT_COUNTS} == {"audited": 4, "reproduced": 3, "frozen": 2, "shake": 1,
                                                      "squeeze": 2, "pen_over_5mm": 2, "spin_over_2": 1, "other": 2}
    md = (tmp_path / "report.md").read_text()
    assert "### Grasp audit (e2r audit)" in md and "| pb_mug | E2R | 2 | 4 | 3 | 2 | 1 | 2 | 2 | 1 | 2 (mujoco) |" in md


def test_audit_of_a_pybullet_run(tmp_path):
    """The same audit on a PyBullet run: its stored Baxter grasp of the gelatin box, held by the
    fingers alone and carried by them, without the transfer column."""
    with np.load(FIXTURES / "baxter_2f_grasps.npz") as f:
        grasps = f["gelatin_box_success"][:1]
    task = make_task("baxter_2f", "gelatin_box")
    out = task.evaluate(grasps)
    assert out.success.all()
    d = tmp_path / "run"
    d.mkdir()
    arch = SuccessArchive(grasps.shape[1])
    arch.add(grasps, out, np.arange(1), np.zeros(1, np.int64))
    run = {"robot": "baxter_2f", "object": "gelatin_box", "algo": "e2r", "seed": 0}
    (d / "config.json").write_text(json.dumps({"run": run, "task": task.describe()}))
    save_repertoire(d, arch, meta={**run, "genome_dim": task.genome_dim, "episode_steps": task.episode_steps})
    task.close()
    doc = audit(d, sim="none")
    (row,) = doc["rows"]
    assert doc["backend"] == "pybullet" and row["reproduced"] and row["reason"] == "ok" and row["other"] is None
    assert set(map(int, row["links"].split())) <= {7, 8} and row["carried"] == pytest.approx(1.0, abs=0.05)
    assert row["frozen"] and row["kind"] == "squeeze" and row["lift_mm"] > 20.0
