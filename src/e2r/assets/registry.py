"""Robots and objects, registered by name.

The built-in ones are packs shipped inside the package (``e2r/packs/robots/<name>/robot.toml``,
``e2r/packs/objects/<name>/object.toml``), read when ``e2r`` is imported (TOML only, no simulator):

* ``kuka_claw`` + ``pb_mug`` need nothing but the ``pybullet`` wheel (its ``pybullet_data``). The
  scene follows the Kuka claw environment of NSMBS (gym-baxter-grabbing ``kuka_grasping.py``):
  floor at z = -1 m, a 1.4 x 1.4 m table whose top is at z = -0.2 m, the robot base beside the table
  and the object 0.6 m in front of the base.
* ``baxter_2f``, ``kuka_allegro`` and the YCB objects (``apple``, ``chips_can``, ``gelatin_box``,
  ``mug``, ``power_drill``) follow qd_grasp's scenes; their model files ship inside the package,
  next to their spec files (licences and provenance: ``e2r/packs/NOTICE.md``).

User packs in an asset folder (``DIR/robots/<name>/robot.toml``, ``DIR/objects/<name>/object.toml``)
are registered by name when that folder is given (see :mod:`e2r.assets.packs` and ``docs/assets.md``). A
user pack with the name of a built-in one overrides it while that folder is given (one warning line
says so); without the folder the built-in one is used again.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path

from e2r.assets import packs as _packs
from e2r.assets.specs import (
    ASSETS,
    ASSETS_ENV,
    ObjectSpec,
    RobotSpec,
    asset_folders,
    resolve_model,
)
from e2r.errors import AssetError, UnknownNameError

log = logging.getLogger(__name__)

BUILTIN = "built-in"

_builtin_robots, _builtin_objects = _packs.load_folder(_packs.BUILTIN_DIR)
BUILTINS: dict[str, dict] = {"robot": dict(_builtin_robots), "object": dict(_builtin_objects)}
"""The built-in specs by kind and name (kept when a user pack overrides one of them)."""
_noticed: set[tuple[str, str, str]] = set()

ROBOTS: dict[str, RobotSpec] = dict(sorted(_builtin_robots.items()))
"""Registered robots by name (the built-in ones, then any registered pack)."""
OBJECTS: dict[str, ObjectSpec] = dict(sorted(_builtin_objects.items()))
"""Registered objects by name."""
SOURCES: dict[tuple[str, str], str] = {("robot", n): BUILTIN for n in ROBOTS} | {("object", n): BUILTIN for n in OBJECTS}
"""("robot" | "object", name) -> "built-in" or the pack's folder."""

KUKA_CLAW = ROBOTS["kuka_claw"]
PB_MUG = OBJECTS["pb_mug"]
DEFAULT_ROBOT = KUKA_CLAW.name
DEFAULT_OBJECT = PB_MUG.name


def _available(kind: str, names, folders: list[Path]) -> str:
    extra: list[str] = []
    for folder in folders:
        r, o = _packs.pack_names(folder)
        extra += r if kind == "robot" else o
    return ", ".join(sorted(set(names) | set(extra)))


def _lookup(kind: str, name: str, assets: str | os.PathLike | list | None, _visiting: frozenset = frozenset()):
    """A Python-registered spec, else the pack read afresh from the first asset folder that has it
    (so an edited spec file is picked up; it overrides a built-in of that name), else the built-in
    spec, else a pack registered earlier."""
    table = ROBOTS if kind == "robot" else OBJECTS
    if name in table and SOURCES.get((kind, name)) == "python":
        return table[name]
    folders = asset_folders(assets)
    for folder in folders:
        path = folder / f"{kind}s" / name / (_packs.ROBOT_FILE if kind == "robot" else _packs.OBJECT_FILE)
        if not path.is_file():
            continue
        if kind == "robot":  # a pack may extend another pack of the asset folders: register that one first
            parent = _packs.read_toml(path).get("extends")
            if isinstance(parent, str) and SOURCES.get(("robot", parent)) not in (BUILTIN, "python") \
                    and parent not in _visiting | {name}:
                try:
                    _lookup("robot", parent, folders, _visiting | {name})
                except UnknownNameError:
                    pass  # robot_from_toml names the file and its 'extends' field
            spec = _packs.robot_from_toml(path, parents={**ROBOTS, **BUILTINS["robot"]})  # extends a built-in name: the built-in
        else:
            spec = _packs.object_from_toml(path)
        _register(kind, table, spec, str(path.parent))
        return spec
    if name in BUILTINS[kind]:
        if SOURCES.get((kind, name)) != BUILTIN:  # an override registered earlier: its folder is not given now
            table[name] = BUILTINS[kind][name]
            SOURCES[(kind, name)] = BUILTIN
        return BUILTINS[kind][name]
    if name in table:
        return table[name]
    hint = "" if folders else f" (packs in an asset folder: pass --assets DIR or set {ASSETS_ENV})"
    raise UnknownNameError(f"unknown {kind} {name!r}; available {kind}s: {_available(kind, table, folders)}{hint}")


def get_robot(name: str, assets: str | os.PathLike | list | None = None) -> RobotSpec:
    """The robot registered as ``name``, else the pack ``<folder>/robots/<name>/`` of the first asset
    folder that has one (``assets``: a folder or several, default ``$E2R_ASSETS``), which is then
    registered. Raises UnknownNameError listing the valid names, AssetError for a malformed pack."""
    return _lookup("robot", name, assets)


def get_object(name: str, assets: str | os.PathLike | list | None = None) -> ObjectSpec:
    """The object registered as ``name``, else the pack ``<folder>/objects/<name>/`` (see :func:`get_robot`)."""
    return _lookup("object", name, assets)


def _register(kind: str, table: dict, spec, source: str | None) -> None:
    """Register ``spec`` in ``table``; ``source`` is its pack folder. A pack with the name of a
    built-in overrides it (one warning line, once per pack folder)."""
    key = (kind, spec.name)
    if source is not None and spec.name in BUILTINS[kind] and (kind, spec.name, source) not in _noticed:
        _noticed.add((kind, spec.name, source))
        log.warning("the %s pack %s overrides the built-in %s %r", kind, source, kind, spec.name)
    table[spec.name] = spec
    SOURCES[key] = source or "python"


def register_robot(spec: RobotSpec, source: str | None = None) -> None:
    """Register ``spec`` under its name; ``source`` is the pack's folder (a pack overrides a built-in of that name)."""
    _register("robot", ROBOTS, spec, source)


def register_object(spec: ObjectSpec, source: str | None = None) -> None:
    """Register ``spec`` under its name; ``source`` is the pack's folder (a pack overrides a built-in of that name)."""
    _register("object", OBJECTS, spec, source)


def register_folder(assets: str | os.PathLike | list) -> tuple[list[str], list[str]]:
    """Load and register every pack of the asset folder(s) ``assets``; returns (robot names, object names)."""
    robot_names: list[str] = []
    object_names: list[str] = []
    for folder in reversed(asset_folders(assets)):  # the first folder wins a name clash
        robots, objects = _packs.load_folder(folder, parents={**ROBOTS, **BUILTINS["robot"]})
        for name, spec in robots.items():
            register_robot(spec, source=str(folder / "robots" / name))
        for name, spec in objects.items():
            register_object(spec, source=str(folder / "objects" / name))
        robot_names += robots
        object_names += objects
    return sorted(set(robot_names)), sorted(set(object_names))


def bind_assets(spec, folders: list[Path]):
    """``spec`` with ``root = "assets"`` replaced by the first of ``folders`` that holds its model
    (other specs unchanged). Raises AssetError naming the spec, or the missing file."""
    if spec.root != ASSETS:
        return spec
    if not folders:
        kind = "robot" if isinstance(spec, RobotSpec) else "object"
        raise AssetError(f"{kind} {spec.name!r} needs the asset folder (its model is <assets>/{spec.model}): "
                         f"pass --assets DIR (Python: assets=DIR) or set {ASSETS_ENV}")
    resolve_model(ASSETS, spec.model, folders)  # AssetError naming the missing file
    root = next(f for f in folders if (f / spec.model).is_file())
    return dataclasses.replace(spec, root=str(root))


def model_status(spec: RobotSpec | ObjectSpec, assets: str | os.PathLike | list | None = None) -> str:
    """"ok" when every model file of ``spec`` is found, parses (well-formed URDF/SDF) and its meshes
    exist and are non-empty; else what is wrong (one line)."""
    try:
        folders = asset_folders(assets)
    except AssetError as exc:
        return str(exc)
    problems = _packs.spec_problems(spec, folders)
    return "ok" if not problems else "; ".join(problems)
