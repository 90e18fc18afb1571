"""Robots and objects as data: packs (a TOML spec beside its model files), the registry of names,
mesh import and convex decomposition. Nothing here imports a simulator at import time.

* :mod:`e2r.assets.specs`: the spec dataclasses (``RobotSpec``, ``ObjectSpec``, ``SimConfig``, ...)
  and the asset search path;
* :mod:`e2r.assets.packs`: reading and checking pack folders (``robot.toml``, ``object.toml``);
* :mod:`e2r.assets.registry`: the built-in and user packs by name (``ROBOTS``, ``OBJECTS``);
* :mod:`e2r.assets.meshes`: OBJ/STL reading and writing, mass properties, surface samples;
* :mod:`e2r.assets.mesh_import`: ``e2r assets import-object`` (a mesh becomes an object pack);
* :mod:`e2r.assets.decompose`: convex decomposition of collision meshes (``e2r assets decompose``).

The names of :mod:`e2r.assets.packs` are importable from ``e2r.assets`` (its path before 0.2).
"""

from e2r.assets.packs import *  # noqa: F403 (the pre-0.2 module e2r.assets)
from e2r.assets.packs import __all__  # noqa: F401
