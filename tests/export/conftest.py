"""Fixtures of the export and view tests: a run made from the stored kuka_claw + pb_mug successes."""

from pathlib import Path

import numpy as np
import pytest

from export_helpers import write_run


@pytest.fixture(scope="session")
def claw_successes(claw_task, claw_genomes):
    """The stored successes and their outcomes (evaluated once)."""
    g = claw_genomes["success"]
    out = claw_task.evaluate(g)
    assert out.success.all()
    return g, out


@pytest.fixture(scope="session")
def claw_run(tmp_path_factory, claw_task, claw_successes) -> Path:
    """A run with 3 stored successes."""
    g, out = claw_successes
    return write_run(tmp_path_factory.mktemp("export") / "run", claw_task, g[:3], out[np.arange(3)])
