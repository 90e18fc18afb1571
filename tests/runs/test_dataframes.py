"""Repertoire.to_dataframe and metrics.load_metrics (the optional pandas extra)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from e2r import load_repertoire
from e2r.metrics import flatten_record, load_metrics, read_metrics_jsonl
from e2r.runs.run import RunConfig, run

sys.path.insert(0, str(Path(__file__).parent))
from test_run import toy_evaluate  # noqa: E402

pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("df") / "r"
    run(RunConfig(algo="e2r", budget=120, seed=3, params={"mu": 12, "lambda_": 6, "g_r": 2}), d, progress=False,
        evaluate=toy_evaluate)
    return d


def test_repertoire_dataframe_has_one_row_per_success(toy_run):
    rep = load_repertoire(toy_run)
    df = rep.to_dataframe()
    assert len(df) == len(rep) > 0
    np.testing.assert_array_equal(df["rollout_index"].to_numpy(), rep.rollout_index)
    np.testing.assert_array_equal(df[[f"genome_{j}" for j in range(22)]].to_numpy(), rep.genome)
    np.testing.assert_array_equal(df[["b3_qx", "b3_qy", "b3_qz", "b3_qw"]].to_numpy(), rep.b3)
    np.testing.assert_array_equal(df[["contact_point_x", "contact_point_y", "contact_point_z"]].to_numpy(),
                                  rep.contact_point)
    assert (df["path_len"].to_numpy() == [len(rep.path(i)) for i in range(len(rep))]).all()


def test_metrics_are_flattened_one_row_per_generation(toy_run):
    recs = read_metrics_jsonl(toy_run)
    df = load_metrics(toy_run)
    assert len(df) == len(recs) and list(df["generation"]) == [r["generation"] for r in recs]
    assert {"rollouts", "successes", "eligible.b1", "novelty.b1.mean", "approach_coverage"} <= set(df.columns)
    assert df["novelty.b1.mean"].iloc[-1] == recs[-1]["novelty"]["b1"]["mean"]
    assert flatten_record({"a": {"b": {"c": 1}}, "d": 2}) == {"a.b.c": 1, "d": 2}


def test_a_run_without_success_gives_an_empty_dataframe_with_the_columns(toy_run, tmp_path):
    def never(genomes):
        g = genomes.copy()
        g[:, 1] = -1.0  # toy_evaluate: no success below gene 1 = 0.3
        return toy_evaluate(g)

    run(RunConfig(budget=24, params={"mu": 12, "lambda_": 6}), tmp_path / "none", progress=False, evaluate=never)
    rep = load_repertoire(tmp_path / "none")
    assert len(rep) == 0
    df = rep.to_dataframe()
    assert len(df) == 0 and list(df.columns) == list(load_repertoire(toy_run).to_dataframe().columns)
    assert "genome_21" in df.columns
