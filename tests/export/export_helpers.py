"""Run directories made from the stored kuka_claw + pb_mug successes (tests/fixtures), for export and view."""

import json
from pathlib import Path

import numpy as np
import pytest

from e2r.core.archive import SuccessArchive
from e2r.runs.repertoire import save_repertoire


def write_run(d: Path, task, genomes: np.ndarray, outcomes, algo: str = "e2r", seed: int = 0,
              rollout_index=None) -> Path:
    """A run directory (config.json + repertoire) holding ``genomes`` as its successes."""
    d.mkdir(parents=True, exist_ok=True)
    archive = SuccessArchive(genomes.shape[1])
    if len(genomes):
        idx = np.arange(len(genomes)) if rollout_index is None else np.asarray(rollout_index)
        archive.add(genomes, outcomes, idx, np.zeros(len(genomes), np.int64))
    run = {"robot": task.robot.name, "object": task.object.name, "algo": algo, "seed": seed}
    (d / "config.json").write_text(json.dumps({"run": run}))
    save_repertoire(d, archive, meta={**run, "genome_dim": task.genome_dim, "episode_steps": task.episode_steps})
    return d
