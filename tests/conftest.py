from pathlib import Path

import numpy as np
import pytest

from e2r._pybullet import pb  # noqa: F401  loaded before any test module imports coacd (see e2r.assets.decompose.coacd_version)

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="session")
def claw_genomes() -> dict[str, np.ndarray]:
    """Hand-made kuka_claw + pb_mug genomes (tests/fixtures/make_fixtures.py) and their stored outcomes."""
    with np.load(FIXTURES / "kuka_claw_pb_mug.npz", allow_pickle=False) as d:
        return {k: d[k] for k in d.files}


@pytest.fixture(scope="session")
def claw_task():
    """The default task, its world built once for the whole session."""
    from e2r import make_task

    task = make_task("kuka_claw", "pb_mug")
    yield task
    task.close()


@pytest.fixture(autouse=True)
def _registry_restored():
    """Each test starts from the built-in registry: packs a test registers (from a temporary asset
    folder or Python) do not leak into the tests that run after it, whatever their order."""
    from e2r.assets import registry

    saved = (dict(registry.ROBOTS), dict(registry.OBJECTS), dict(registry.SOURCES))
    yield
    for table, old in zip((registry.ROBOTS, registry.OBJECTS, registry.SOURCES), saved):
        table.clear()
        table.update(old)
