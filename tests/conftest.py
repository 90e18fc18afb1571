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
