"""``e2r view``: the page (real PyBullet re-runs), and that it works in a real headless Chromium."""

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from export_helpers import write_run
from e2r.cli import main
from e2r.errors import E2RError
from e2r.export.view import build_view, decimate

pytestmark = pytest.mark.sim

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, claw_task, claw_successes):
    """A campaign layout with three runs: e2r (6 grasps), ns (none) and random (3)."""
    g, out = claw_successes
    d = tmp_path_factory.mktemp("view") / "camp"
    write_run(d / "runs/kuka_claw/pb_mug/e2r/s0", claw_task, g[:6], out[np.arange(6)])
    write_run(d / "runs/kuka_claw/pb_mug/ns/s2", claw_task, np.zeros((0, g.shape[1])), None, algo="ns", seed=2)
    write_run(d / "runs/kuka_claw/pb_mug/random/s1", claw_task, g[6:9], out[np.arange(6, 9)], algo="random", seed=1)
    np.savez(d / "runs/kuka_claw/pb_mug/e2r/s0/robustness.npz", grasp_index=np.arange(6),
             mdr_score=np.array([0.9, 0.2, 0.6, 0.1, np.nan, 0.3]))  # 2 of the 6 at >= 0.5, 1 unscored
    return d


@pytest.fixture(scope="module")
def page(campaign):
    res = build_view(campaign, campaign / "page.html", animate=3)
    return campaign / "page.html", res


def _data(path) -> dict:
    text = path.read_text()
    m = re.search(r'<script id="e2r-data" type="application/json">(.*?)</script>', text, re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


def test_page_is_self_contained_and_holds_every_grasp(page):
    path, res = page
    text = path.read_text()
    assert res["runs"] == 3 and res["paths"] == 9 and res["animated"] == 3
    assert not re.search(r"<script[^>]+src=", text) and "<link" not in text  # nothing fetched: opens offline
    assert "plotly.js v" in text or "plotly.js" in text
    doc = _data(path)
    assert [r["algo"] for r in doc["runs"]] == ["e2r", "ns", "random"] and [r["n"] for r in doc["runs"]] == [6, 0, 3]
    assert len(doc["grasps"]) == 9 and sum("a" in g for g in doc["grasps"]) == 3
    assert {g["run"] for g in doc["grasps"] if "a" in g} == {0, 2}  # animations spread over the runs with grasps
    assert all(2 <= len(g["p"]) <= 24 and len(g["p"]) == len(g["t"]) for g in doc["grasps"])
    assert doc["object"] and doc["links"] and doc["table"] and doc["criteria"] == ["mdr"]
    assert [g["rob"].get("mdr") for g in doc["grasps"][:6]] == [0.9, 0.2, 0.6, 0.1, None, 0.3]
    a = doc["anim"]["0"]
    assert len(a["L"]) == len(a["O"]) == len(a["T"]) and len(a["L"][0]) == len(doc["home"])
    assert res["bytes"] < 6_500_000  # plotly.js is ~4.8 MB of it


def test_decimate_keeps_the_shape():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    from scipy.spatial import ConvexHull

    f = ConvexHull(v).simplices
    nv, nf = decimate(v, f, 500)
    assert 200 <= len(nf) <= 1500 < len(f) and nf.max() < len(nv)
    assert np.abs(np.linalg.norm(nv, axis=1) - 1).max() < 0.2


def test_single_run_and_bad_input(campaign, claw_task, tmp_path, monkeypatch, capsys):
    run = campaign / "runs/kuka_claw/pb_mug/random/s1"
    res = build_view(run, tmp_path / "one.html", animate=0)
    assert res["runs"] == 1 and res["paths"] == 3 and res["animated"] == 0
    empty = write_run(tmp_path / "empty", claw_task, np.zeros((0, claw_task.genome_dim)), None)
    with pytest.raises(E2RError, match="empty: no successful grasp to show"):
        build_view(empty)
    with pytest.raises(E2RError, match="neither a run"):
        build_view(tmp_path)
    with pytest.raises(E2RError, match="cannot write"):
        build_view(run, tmp_path / "one.html" / "x.html")
    two = tmp_path / "two"
    shutil.copytree(campaign / "runs", two / "runs")
    cfg = two / "runs/kuka_claw/pb_mug/random/s1/config.json"
    cfg.write_text(cfg.read_text().replace("pb_mug", "apple"))
    with pytest.raises(E2RError, match="2 robot/object pairs .*--robot R --object O"):
        build_view(two)
    mixed = tmp_path / "mixed"
    shutil.copytree(campaign / "runs", mixed / "runs")
    cfg = mixed / "runs/kuka_claw/pb_mug/random/s1/config.json"
    doc = json.loads(cfg.read_text())
    doc["run"]["sim"] = "mujoco"
    cfg.write_text(json.dumps(doc))
    with pytest.raises(E2RError, match="simulated with mujoco and pybullet; a page re-runs its grasps in one backend"):
        build_view(mixed)
    monkeypatch.setitem(__import__("sys").modules, "plotly", None)
    with pytest.raises(E2RError, match=r"needs plotly: pip install 'e2r\[view\]'"):
        build_view(run, tmp_path / "p.html")
    assert main(["view", str(run), "--out", str(tmp_path / "p.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'e2r[view]'" in err


def _browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no Chromium found (apt-get install chromium); the page is tested in a real browser only")


def _chromium(browser, tmp_path, url, *extra, timeout=900) -> subprocess.CompletedProcess:
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--enable-logging=stderr", "--v=0",
           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,800", "--virtual-time-budget=30000",
           *extra, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_page_in_headless_chromium(page, tmp_path):
    from PIL import Image

    browser = _browser()
    path, res = page
    url = path.resolve().as_uri()
    dom = _chromium(browser, tmp_path, url + "#grasp=0", "--dump-dom")
    body = re.search(r"<body[^>]*>", dom.stdout)
    assert body, dom.stderr[-2000:]
    attrs = dict(re.findall(r'(data-[\w-]+)="([^"]*)"', body.group(0)))
    assert attrs["data-ready"] == "1", dom.stderr[-2000:]
    assert attrs["data-errors"] == "0"
    console = [ln for ln in dom.stderr.splitlines() if ":CONSOLE" in ln]
    assert not [ln for ln in console if "Uncaught" in ln or "Error" in ln], console
    assert int(attrs["data-grasps"]) == int(attrs["data-drawn-paths"]) == int(attrs["data-traced-paths"]) == 9
    # the run without a grasp, and its algorithm, are listed, greyed out, and cannot be ticked
    empty = re.findall(r'<label[^>]*title="no grasp found"[^>]*>(.*?)</label>', dom.stdout)
    assert len(empty) == 2 and all("disabled" in e for e in empty), empty
    assert empty[0].endswith(" ns") and empty[1].endswith(" ns/s2 (0)"), empty
    frames = len(_data(path)["anim"]["0"]["L"])
    assert int(attrs["data-animated-frames"]) == frames  # the click handler's animation ran to its end
    dom = _chromium(browser, tmp_path, url + "#grasp=6&frame=3", "--dump-dom")  # one frame of the first random grasp
    assert "random/s1 grasp 0 (first touch at step" in dom.stdout and "t = 0.40 s" in dom.stdout
    # the filters: robustness >= 0.5 keeps 2 scored e2r grasps, the unscored one and the 3 random ones
    dom = _chromium(browser, tmp_path, url + "#robust=0.5&crit=mdr", "--dump-dom")
    assert re.search(r'data-drawn-paths="6"', dom.stdout) and re.search(r'data-traced-paths="6"', dom.stdout)
    dom = _chromium(browser, tmp_path, url + "#robust=0.5&crit=mdr&algos=e2r", "--dump-dom")
    assert re.search(r'data-drawn-paths="3"', dom.stdout) and re.search(r'data-traced-paths="3"', dom.stdout)
    shot = tmp_path / "shot.png"
    _chromium(browser, tmp_path, url, f"--screenshot={shot}")
    im = np.asarray(Image.open(shot).convert("RGB"), np.int64)
    plot = im[:, 300:]  # right of the side panel: the WebGL canvas
    non_white = (plot.sum(axis=2) < 720).mean()
    colours = len(np.unique(plot.reshape(-1, 3)[::7], axis=0))
    assert non_white > 0.2 and colours > 200, (non_white, colours)  # table, robot, paths drawn; not blank
    table = np.abs(plot - np.array([160, 120, 74])).sum(axis=2) < 60  # the table's brown, shaded
    assert table.mean() > 0.02
