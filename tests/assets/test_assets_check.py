"""`e2r objects` / `e2r robots` say ok only for packs whose models parse and whose meshes exist;
`e2r assets check` says what is wrong."""

from __future__ import annotations

import shutil

from e2r.assets.packs import BUILTIN_DIR
from e2r.cli import main


def _pack(tmp_path, name: str):
    d = tmp_path / "objects" / name
    shutil.copytree(BUILTIN_DIR / "objects" / "apple", d)
    spec = d / "object.toml"
    spec.write_text(spec.read_text().replace('name = "apple"', f'name = "{name}"'))
    return d


def test_listing_and_check_name_the_problem(tmp_path, capsys):
    (_pack(tmp_path, "badxml") / "model.urdf").write_text("<robot><link")
    (_pack(tmp_path, "nomesh") / "collision.obj").unlink()
    _pack(tmp_path, "fine")
    assert main(["objects", "--assets", str(tmp_path)]) == 0
    rows = {line.split("\t")[0]: line for line in capsys.readouterr().out.splitlines()}
    assert "models: ok" in rows["fine"] and "models: ok" in rows["apple"]
    assert "not valid XML" in rows["badxml"] and "models: ok" not in rows["badxml"]
    assert "collision.obj" in rows["nomesh"] and "models: ok" not in rows["nomesh"]
    assert main(["assets", "check", "--assets", str(tmp_path), "badxml", "nomesh", "fine", "kuka_claw"]) == 1
    out = capsys.readouterr()
    lines = dict((line.split("\t")[1], line.split("\t")[2]) for line in out.out.splitlines())
    assert lines["fine"] == "ok" and lines["kuka_claw"] == "ok"
    assert "model.urdf is not valid XML" in lines["badxml"]
    assert "mesh file not found" in lines["nomesh"] and "collision.obj" in lines["nomesh"]
    assert "2 of 4 pack(s) have a problem" in out.err
    assert main(["assets", "check", "--assets", str(tmp_path), "fine"]) == 0
    assert main(["assets", "check", "nosuch"]) == 2
    assert "no robot or object pack named 'nosuch'" in capsys.readouterr().err


def test_every_built_in_pack_checks_ok(capsys):
    from e2r.assets.registry import BUILTIN, SOURCES

    names = sorted({name for (_, name), src in SOURCES.items() if src == BUILTIN})
    assert main(["assets", "check", *names]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) >= 9 and all(line.endswith("\tok") for line in out)
