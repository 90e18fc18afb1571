from pathlib import Path

import numpy as np
import pytest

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


SHARED_ASSETS = Path(__file__).resolve().parents[1] / ".." / "shared" / "assets"
"""The asset folder with the Baxter, Allegro and YCB models: ``../shared/assets`` beside the repository."""


@pytest.fixture(scope="session")
def shared_assets() -> Path:
    """The shared asset folder; the test is skipped (with the reason) when it is not there."""
    if not (SHARED_ASSETS / "robots").is_dir() or not (SHARED_ASSETS / "objects").is_dir():
        pytest.skip(f"asset folder {SHARED_ASSETS.resolve()} not found (it holds the baxter_2f, kuka_allegro and YCB "
                    "models); put it there to run this test")
    return SHARED_ASSETS.resolve()
