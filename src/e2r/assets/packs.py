"""Robot and object packs: a folder holding model file(s) and a small TOML spec.

Layout of an asset folder (``--assets DIR``, ``assets=DIR`` or ``$E2R_ASSETS``)::

    DIR/robots/<name>/robot.toml     + the URDF/SDF and its meshes
    DIR/objects/<name>/object.toml   + the URDF and its meshes

A spec file holds the fields of :class:`e2r.assets.specs.RobotSpec` / :class:`e2r.assets.specs.ObjectSpec`
(nested tables ``[scene]``, ``[success]`` and ``[per_object.<object>]`` for robots). Two keys are
pack-only:

* ``root``: where ``model`` is found: ``"pack"`` (default: the folder of the spec file),
  ``"assets"`` (the asset folder's root) or ``"pybullet_data"``;
* ``extends`` (robots only): the name of another robot whose fields this pack starts from.

The built-in robots and objects are packs too (``e2r/packs/robots/*/robot.toml`` and
``e2r/packs/objects/*/object.toml`` inside the package); their models are in ``pybullet_data``
(kuka_claw, pb_mug) or next to their spec files (Baxter, Allegro and the YCB objects; licences and
provenance in ``e2r/packs/NOTICE.md`` and ``e2r/packs/LICENSES/``). Nothing here imports pybullet.
See ``docs/assets.md``.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from e2r.assets.specs import ASSETS, PYBULLET_DATA, ObjectSpec, RobotSpec
from e2r.errors import AssetError

ROBOT_FILE = "robot.toml"
OBJECT_FILE = "object.toml"
BUILTIN_DIR = Path(__file__).parent.parent / "packs"
"""The package's own packs (an asset folder: spec files and the model files they name)."""

YCB_ATTRIBUTION = ("YCB Object and Model Set (B. Calli, A. Walsman, A. Singh, S. Srinivasa, P. Abbeel, A. M. Dollar, "
                   "\"Benchmarking in Manipulation Research\", IEEE RAM 2015), CC-BY-4.0")
"""Attribution of the built-in YCB objects' geometry and textures (CC-BY-4.0 asks for it)."""

PACK_ROOT = "pack"
"""``root`` value meaning "the folder of the spec file" (the default for packs)."""

# ----------------------------------------------------------------------------------------------
# TOML -> dataclass
def _convert(value: Any, hint: Any, file: str, field: str) -> Any:
    """``value`` read from TOML for ``field``, checked and converted to the type ``hint`` (tuples
    from arrays, dataclasses from tables). AssetError names ``file`` and ``field``."""
    where = f"{file}: field {field!r}"
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        (opt,) = [a for a in args if a is not type(None)]
        return _convert(value, opt, file, field)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise AssetError(f"{where} must be a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise AssetError(f"{where} must be an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise AssetError(f"{where} must be true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise AssetError(f"{where} must be a string, got {value!r}")
        return value
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise AssetError(f"{where} must be a table, got {value!r}")
        return _build(hint, value, file, prefix=f"{field}.")
    if origin is tuple:
        args = typing.get_args(hint)
        variadic = len(args) == 2 and args[1] is Ellipsis
        if isinstance(value, dict) and variadic and typing.get_origin(args[0]) is tuple \
                and typing.get_args(args[0])[0] is str:
            # a table {key = value} for a tuple of (name, value) pairs, e.g. [per_object.mug]
            inner = typing.get_args(args[0])[1]
            return tuple((k, _convert(v, inner, file, f"{field}.{k}")) for k, v in value.items())
        if not isinstance(value, (list, tuple)):
            raise AssetError(f"{where} must be an array, got {value!r}")
        if variadic:
            return tuple(_convert(v, args[0], file, f"{field}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise AssetError(f"{where} must have {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, file, f"{field}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    raise AssetError(f"{where}: unsupported field type {hint!r}")  # pragma: no cover - a spec bug


def _build(cls: type, table: dict, file: str, prefix: str = "") -> Any:
    """An instance of the dataclass ``cls`` from a TOML table; unknown keys are errors."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(table) - set(names))
    if unknown:
        where = f"table [{prefix[:-1]}]" if prefix else "the spec"
        raise AssetError(f"{file}: unknown field(s) {', '.join(repr(prefix + u) for u in unknown)} in {where}; "
                         f"valid fields: {', '.join(names)}")
    missing = [f.name for f in dataclasses.fields(cls)
               if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and f.name not in table]
    if missing:
        raise AssetError(f"{file}: required field(s) {', '.join(repr(prefix + m) for m in missing)} missing")
    kwargs = {k: _convert(v, hints[k], file, prefix + k) for k, v in table.items()}
    try:
        return cls(**kwargs)
    except AssetError as exc:  # a value the spec's own checks refuse (they name the field)
        raise AssetError(f"{file}: {exc}") from None


def read_toml(path: Path) -> dict:
    """The TOML document in ``path``; AssetError names the file (and the line) when it is not valid."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise AssetError(f"spec file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise AssetError(f"spec file {path} is not valid TOML: {exc}") from None
    except OSError as exc:
        raise AssetError(f"cannot read spec file {path}: {exc}") from None


def _pop_root(doc: dict, path: Path) -> str:
    """The spec's ``root`` (removed from ``doc``): an absolute folder, "assets" or "pybullet_data"."""
    root = doc.pop("root", PACK_ROOT)
    if root == PACK_ROOT:
        return str(path.parent.resolve())
    if root in (ASSETS, PYBULLET_DATA):
        return root
    raise AssetError(f"{path}: field 'root' must be \"pack\", \"assets\" or \"pybullet_data\", got {root!r}")


def _check_name(doc: dict, path: Path) -> None:
    name = doc.setdefault("name", path.parent.name)
    if name != path.parent.name:
        raise AssetError(f"{path}: field 'name' is {name!r} but the pack's folder is {path.parent.name!r}; "
                         "the folder name is the pack's name: make them equal")


def _merge(base: dict, over: dict) -> dict:
    """``base`` updated with ``over``, tables merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def robot_from_toml(path: Path, parents: dict[str, RobotSpec] | None = None) -> RobotSpec:
    """The :class:`RobotSpec` in ``path`` (a ``robot.toml``). ``parents`` (name -> spec) resolves
    ``extends``: the pack then starts from that robot's fields (tables merged key by key) and keeps
    its model unless it sets ``model`` or ``root``."""
    path = Path(path)
    doc = read_toml(path)
    _check_name(doc, path)
    parent_name = doc.pop("extends", None)
    if parent_name is None:
        root = _pop_root(doc, path)
        return _build(RobotSpec, {**doc, "root": root}, str(path))
    if not isinstance(parent_name, str) or parent_name not in (parents or {}):
        known = ", ".join(sorted(parents or {}))
        raise AssetError(f"{path}: field 'extends' names robot {parent_name!r}, which is not known (known: {known})")
    base = dataclasses.asdict(parents[parent_name])
    base["per_object"] = dict(base["per_object"])
    root = _pop_root(doc, path) if ("root" in doc or "model" in doc) else base["root"]
    return _build(RobotSpec, {**_merge(base, doc), "root": root}, str(path))


def object_from_toml(path: Path) -> ObjectSpec:
    """The :class:`ObjectSpec` in ``path`` (an ``object.toml``)."""
    path = Path(path)
    doc = read_toml(path)
    _check_name(doc, path)
    if "extends" in doc:
        raise AssetError(f"{path}: field 'extends' is only supported for robots")
    root = _pop_root(doc, path)
    return _build(ObjectSpec, {**doc, "root": root}, str(path))


# ----------------------------------------------------------------------------------------------
# folders
def robot_pack(folder: Path, name: str, parents: dict[str, RobotSpec] | None = None) -> RobotSpec | None:
    """The robot pack ``folder/robots/<name>/robot.toml``, or None if there is none."""
    path = Path(folder) / "robots" / name / ROBOT_FILE
    return robot_from_toml(path, parents) if path.is_file() else None


def object_pack(folder: Path, name: str) -> ObjectSpec | None:
    """The object pack ``folder/objects/<name>/object.toml``, or None if there is none."""
    path = Path(folder) / "objects" / name / OBJECT_FILE
    return object_from_toml(path) if path.is_file() else None


def pack_names(folder: Path) -> tuple[list[str], list[str]]:
    """Names of the robot packs and object packs in ``folder`` (folders holding a spec file)."""
    folder = Path(folder)
    robots = sorted(p.parent.name for p in folder.glob(f"robots/*/{ROBOT_FILE}"))
    objects = sorted(p.parent.name for p in folder.glob(f"objects/*/{OBJECT_FILE}"))
    return robots, objects


def load_folder(folder: Path, parents: dict[str, RobotSpec] | None = None) -> tuple[dict[str, RobotSpec], dict[str, ObjectSpec]]:
    """Every pack in ``folder``: (robots, objects) by name. ``extends`` may name a built-in robot or
    another robot of the folder."""
    robots_n, objects_n = pack_names(folder)
    known = dict(parents or {})
    robots: dict[str, RobotSpec] = {}
    pending = list(robots_n)
    while pending:  # packs that extend other packs of the folder are loaded after them
        progressed = False
        for name in list(pending):
            ext = read_toml(Path(folder) / "robots" / name / ROBOT_FILE).get("extends")
            if ext in pending and ext != name:
                continue
            robots[name] = known[name] = robot_from_toml(Path(folder) / "robots" / name / ROBOT_FILE, known)
            pending.remove(name)
            progressed = True
        if not progressed:
            raise AssetError(f"robot packs {pending} in {folder} extend each other in a cycle")
    objects = {name: object_from_toml(Path(folder) / "objects" / name / OBJECT_FILE) for name in objects_n}
    return robots, objects


# ----------------------------------------------------------------------------------------------
# model files
def _check_mesh(mesh: Path, urdf: Path) -> None:
    if not mesh.is_file():
        raise AssetError(f"{urdf}: mesh file not found: {mesh} (referenced by a <mesh filename=...>)")
    suffix = mesh.suffix.lower()
    try:
        if suffix == ".obj":
            with open(mesh, "rb") as fh:
                if not any(line.startswith(b"v ") for line in fh):
                    raise AssetError(f"{urdf}: mesh {mesh} is malformed: an OBJ file without vertices ('v x y z' lines)")
        elif suffix == ".stl":
            size = mesh.stat().st_size
            with open(mesh, "rb") as fh:
                head = fh.read(84)
            binary_ok = len(head) == 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little") and size > 84
            if not binary_ok and not head.lstrip().lower().startswith(b"solid"):
                raise AssetError(f"{urdf}: mesh {mesh} is malformed: neither a binary nor an ASCII STL file")
    except OSError as exc:
        raise AssetError(f"{urdf}: cannot read mesh {mesh}: {exc}") from None


def check_model(path: Path) -> None:
    """Light checks of a model file before PyBullet loads it: a URDF must be well-formed XML whose
    meshes exist and are non-empty OBJ/STL files; an SDF must be well-formed XML. Raises AssetError
    naming the file (and the mesh)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".urdf", ".sdf"):
        raise AssetError(f"model {path} must be a .urdf or .sdf file (check the spec's 'model' field)")
    try:
        tree = ET.parse(path)
    except ET.ParseError as exc:
        raise AssetError(f"model {path} is not valid XML: {exc} (check the spec's 'model' field)") from None
    except OSError as exc:
        raise AssetError(f"cannot read model {path}: {exc}") from None
    if suffix == ".sdf":
        for uri in tree.iter("uri"):  # mesh files; PyBullet reads "/meshes/x" relative to the SDF too
            name = (uri.text or "").strip()
            if not name or name.startswith(("model://", "package://", "http")):
                continue
            mesh = Path(name)
            if not mesh.is_file() and not (path.parent / name.lstrip("/")).is_file():
                raise AssetError(f"{path}: mesh {name!r} not found (relative to {path.parent})")
        return
    if tree.getroot().tag != "robot":
        raise AssetError(f"model {path} is not a URDF: its root element is <{tree.getroot().tag}>, not <robot>")
    for mesh in tree.iter("mesh"):
        name = mesh.get("filename")
        if not name:
            raise AssetError(f"{path}: a <mesh> has no 'filename' attribute")
        if name.startswith("package://"):
            raise AssetError(f"{path}: mesh {name!r} uses package://, which PyBullet cannot resolve; "
                             "write the path relative to the URDF")
        _check_mesh((path.parent / name) if not Path(name).is_absolute() else Path(name), path)


def spec_problems(spec: RobotSpec | ObjectSpec, folders: list[Path]) -> list[str]:
    """What is wrong with the model files of ``spec`` (one phrase each; empty when every model
    file is found, parses, and its meshes exist and are non-empty)."""
    from e2r.assets.specs import ASSETS, resolve_model

    if spec.root == ASSETS and not folders:
        return ["needs the asset folder (--assets DIR or $E2R_ASSETS)"]
    problems = []
    for model in spec_models(spec):
        try:
            path = resolve_model(spec.root, model, folders)
        except AssetError:
            base = folders[0] if spec.root == ASSETS else spec.root
            problems.append(f"missing pybullet_data/{model}" if base == "pybullet_data" else f"missing {Path(base) / model}")
            continue
        try:
            check_model(path)
        except AssetError as exc:
            problems.append(str(exc))
    return problems


def spec_models(spec: RobotSpec | ObjectSpec) -> list[str]:
    """Every model file a spec can load (a robot's per-object models too), relative to its root."""
    models = [spec.model]
    if isinstance(spec, RobotSpec):
        models += [o.model for _, o in spec.per_object if o.model is not None and o.model not in models]
    return models


def model_files(path: Path) -> list[Path]:
    """The model file ``path`` (URDF or SDF) and every mesh file it names that exists (URDF
    ``<mesh filename>``, SDF ``<uri>``; relative to the model's folder), sorted, no repeats."""
    path = Path(path)
    files = {path}
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return [path]
    names = [m.get("filename", "") for m in root.iter("mesh")] + [(u.text or "").strip() for u in root.iter("uri")]
    for name in names:
        if not name or "://" in name:
            continue
        cand = Path(name) if Path(name).is_absolute() and Path(name).is_file() else path.parent / name.lstrip("/")
        if cand.is_file():
            files.add(cand)
    return sorted(files, key=str)


def assets_digest(specs) -> str:
    """A 16-hex-digit hash of every model file the specs' world loads: each spec's model file(s)
    (a robot's per-object model is already chosen by ``for_object``) and the meshes they name,
    content only (not where they are installed). Specs must have a resolved ``root``."""
    import hashlib

    from e2r.assets.specs import resolve_model

    h = hashlib.sha256()
    for spec in specs:
        model = resolve_model(spec.root, spec.model)
        base = model.parent
        for f in model_files(model):
            try:
                rel = str(f.relative_to(base))
            except ValueError:
                rel = f.name
            h.update(f"{type(spec).__name__}:{rel}\0".encode())
            h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()[:16]


__all__ = [
    "BUILTIN_DIR",
    "assets_digest",
    "model_files",
    "YCB_ATTRIBUTION",
    "OBJECT_FILE",
    "ROBOT_FILE",
    "check_model",
    "load_folder",
    "object_from_toml",
    "object_pack",
    "pack_names",
    "robot_from_toml",
    "robot_pack",
    "spec_models",
    "spec_problems",
]


def object_mesh(obj) -> tuple:
    """The object's surface as ``(vertices (v, 3), faces (f, 3))`` in its model (link) frame,
    metres, as the first contact points are stored (``Outcomes.contact_point``).

    Read from the URDF's first ``<visual>`` mesh (the true surface), else its first ``<collision>``
    mesh, with the element's ``origin`` (xyz, rpy), the mesh ``scale`` and the object's
    ``global_scaling`` applied. Raises AssetError when the model has no readable .obj mesh.
    """
    from e2r.assets.specs import resolve_model
    from e2r.assets.meshes import read_obj

    path = resolve_model(obj.root, obj.model)
    if path.suffix.lower() != ".urdf":
        raise AssetError(f"{path}: grasp coverage needs a URDF object model with an .obj mesh")
    try:
        link = ET.parse(path).getroot().find("link")
    except ET.ParseError as exc:
        raise AssetError(f"{path} is not valid XML ({exc})") from None
    for tag in ("visual", "collision"):
        for el in (link.findall(tag) if link is not None else []):
            mesh = el.find("geometry/mesh")
            if mesh is None or not mesh.get("filename", "").lower().endswith(".obj"):
                continue
            file = (path.parent / mesh.get("filename")).resolve()
            if not file.is_file():
                raise AssetError(f"{path}: mesh {file} not found")
            v, f = read_obj(file)
            scale = np.array([float(x) for x in mesh.get("scale", "1 1 1").split()])
            origin = el.find("origin")
            xyz = np.array([float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
            rpy = [float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            cr, sr, cp, sp, cy, sy = (np.cos(rpy[0]), np.sin(rpy[0]), np.cos(rpy[1]), np.sin(rpy[1]),
                                      np.cos(rpy[2]), np.sin(rpy[2]))
            rot = np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                            [-sp, cp * sr, cp * cr]])  # URDF: R = Rz(yaw) Ry(pitch) Rx(roll)
            return ((v * scale) @ rot.T + xyz) * obj.global_scaling, f
    raise AssetError(f"{path} has no .obj visual or collision mesh to measure grasp coverage on")


SURFACE_SAMPLES = 200_000
"""Surface samples of :func:`object_surface_points` (about 400 per 1 cm voxel of a mug)."""


def object_surface_points(obj, n: int = SURFACE_SAMPLES, seed: int = 0) -> np.ndarray:
    """``(n, 3)`` area-uniform, seeded samples of the object's surface (:func:`object_mesh`; object
    frame, m): the reference surface of the grasp-coverage fraction, for runs and reports alike."""
    from e2r.assets.meshes import sample_mesh_surface

    v, f = object_mesh(obj)
    return sample_mesh_surface(v, f, n, seed)
