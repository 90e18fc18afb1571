"""``--format lerobot``: the LeRobot v2.1 layout (pyarrow writer), and read back by ``lerobot`` when it is installed."""

import io
import json

import numpy as np
import pytest

from e2r.errors import E2RError
from e2r.export import export

pytestmark = pytest.mark.sim


@pytest.fixture()
def pyarrow_writer(monkeypatch):
    pytest.importorskip("pyarrow", reason="pyarrow is not installed (pip install 'e2r[lerobot]')")
    monkeypatch.setenv("E2R_LEROBOT_WRITER", "pyarrow")


def test_lerobot_layout(claw_run, tmp_path, pyarrow_writer):
    import pyarrow.parquet as pq
    from PIL import Image

    out = tmp_path / "ds"
    res = export(claw_run, "lerobot", out, indices=[0, 2], images=(32, 24))
    assert res["grasps"] == 2
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 60 and info["total_episodes"] == 2
    assert info["robot_type"] == "kuka_claw" and info["video_path"] is None
    ft = info["features"]
    assert ft["action"]["shape"] == [8] and ft["action"]["names"][0] == "J0.target"
    assert ft["observation.state"]["shape"] == [7 + 4 + 7 + 7 + 4]
    assert ft["observation.images.front"] == {"dtype": "image", "shape": [24, 32, 3],
                                              "names": ["height", "width", "channel"]}
    episodes = [json.loads(x) for x in (out / "meta/episodes.jsonl").read_text().splitlines()]
    stats = [json.loads(x) for x in (out / "meta/episodes_stats.jsonl").read_text().splitlines()]
    assert [e["episode_index"] for e in episodes] == [0, 1] and sum(e["length"] for e in episodes) == info["total_frames"]
    assert json.loads((out / "meta/tasks.jsonl").read_text())["task"].startswith("grasp the pb_mug")
    start = 0
    for e, s in zip(episodes, stats):
        t = pq.read_table(out / f"data/chunk-000/episode_{e['episode_index']:06d}.parquet")
        assert t.num_rows == e["length"] == s["stats"]["action"]["count"][0]
        assert json.loads(t.schema.metadata[b"huggingface"])["info"]["features"]["observation.images.front"] == {"_type": "Image"}
        cols = t.to_pydict()
        assert cols["frame_index"] == list(range(e["length"])) and cols["index"][0] == start
        assert cols["timestamp"][1] == pytest.approx(1 / 60) and cols["next.done"][-1] and not any(cols["next.done"][:-1])
        assert cols["next.reward"][-1] == 1.0 and cols["next.reward"][0] == 0.0
        assert np.array(cols["action"]).shape == (e["length"], 8)
        im = Image.open(io.BytesIO(cols["observation.images.front"][0]["bytes"]))
        assert im.size == (32, 24) and np.asarray(im).std() > 0
        assert len(s["stats"]["observation.images.front"]["mean"]) == 3
        start += e["length"]
    e2r_meta = json.loads((out / "meta/e2r.json").read_text())
    assert e2r_meta["writer"] == "pyarrow" and e2r_meta["arm_joints"][0] == "J0"


def test_lerobot_reads_both_writers_back(claw_run, tmp_path, monkeypatch):
    """Where ``lerobot`` is installed: its own API writes the dataset, and both writers' datasets load."""
    pytest.importorskip("lerobot.datasets.lerobot_dataset", reason="the lerobot library is not installed")
    import pyarrow.parquet as pq
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    api = tmp_path / "api"
    export(claw_run, "lerobot", api, indices=[1], images=(32, 24))
    assert json.loads((api / "meta/e2r.json").read_text())["writer"] == "lerobot"
    monkeypatch.setenv("E2R_LEROBOT_WRITER", "pyarrow")
    own = tmp_path / "own"
    export(claw_run, "lerobot", own, indices=[1], images=(32, 24))
    a, b = LeRobotDataset("e2r/api", root=api), LeRobotDataset("e2r/own", root=own)
    assert a.num_frames == b.num_frames > 0 and a.fps == b.fps == 60 and a.num_episodes == b.num_episodes == 1
    k = a.num_frames // 2
    for key in ("observation.state", "action", "next.reward", "next.done", "timestamp", "observation.images.front"):
        assert np.array_equal(np.asarray(a[k][key]), np.asarray(b[k][key])), key
    ta = pq.read_table(api / "data/chunk-000/episode_000000.parquet")
    tb = pq.read_table(own / "data/chunk-000/episode_000000.parquet")
    assert ta.schema.remove_metadata() == tb.schema.remove_metadata()


def test_lerobot_without_pyarrow_is_one_line(claw_run, tmp_path, monkeypatch):
    monkeypatch.setenv("E2R_LEROBOT_WRITER", "pyarrow")
    monkeypatch.setitem(__import__("sys").modules, "pyarrow", None)
    with pytest.raises(E2RError, match=r"needs pyarrow \(or the lerobot library\): pip install 'e2r\[lerobot\]'"):
        export(claw_run, "lerobot", tmp_path / "x")
    assert not (tmp_path / "x").exists()


def fake_lerobot(root, body: str) -> None:
    """A ``lerobot`` package whose import runs ``body``."""
    (root / "lerobot").mkdir()
    (root / "lerobot" / "__init__.py").write_text(body)


def test_writer_falls_back_only_on_import_error(tmp_path, monkeypatch, caplog):
    """lerobot absent, or present but missing one of its own dependencies (an ImportError): the
    pyarrow writer, with one warning line naming it. Any other error while importing lerobot
    propagates instead of switching writers silently."""
    import logging
    import sys

    pytest.importorskip("pyarrow")
    from e2r.export.lerobot import LeRobotApiWriter, ParquetWriter, writer_class

    monkeypatch.delenv("E2R_LEROBOT_WRITER", raising=False)
    monkeypatch.setitem(sys.modules, "lerobot", None)  # not installed
    with caplog.at_level(logging.WARNING, logger="e2r.export.lerobot"):
        assert writer_class() is ParquetWriter
    (rec,) = caplog.records
    assert rec.levelno == logging.WARNING and "\n" not in rec.getMessage()
    assert "lerobot is not importable" in rec.getMessage() and "pyarrow writer (ParquetWriter)" in rec.getMessage()
    monkeypatch.delitem(sys.modules, "lerobot")
    monkeypatch.syspath_prepend(str(tmp_path))
    fake_lerobot(tmp_path, "import torchvision_not_installed_e2r_test\n")  # a broken install
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="e2r.export.lerobot"):
        assert writer_class() is ParquetWriter
    assert len(caplog.records) == 1 and "torchvision_not_installed_e2r_test" in caplog.records[0].getMessage()
    for mod in [m for m in sys.modules if m == "lerobot" or m.startswith("lerobot.")]:
        monkeypatch.delitem(sys.modules, mod)
    (tmp_path / "lerobot" / "__init__.py").write_text("raise RuntimeError('CUDA driver mismatch')\n")
    with pytest.raises(RuntimeError, match="CUDA driver mismatch"):
        writer_class()
    monkeypatch.setenv("E2R_LEROBOT_WRITER", "pyarrow")  # chosen: no import tried, no warning
    caplog.clear()
    assert writer_class() is ParquetWriter and not caplog.records
    assert LeRobotApiWriter is not ParquetWriter
