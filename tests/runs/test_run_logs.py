"""run.log and the progress bar: a line per generation and a closing line, other libraries' INFO
kept out, and a bar that advances with every rollout that comes back."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import pytest

import e2r.runs.run as run_mod
from e2r.runs.run import RunConfig, run

sys.path.insert(0, str(Path(__file__).parent))
from test_run import toy_evaluate  # noqa: E402


def test_run_log_has_generation_lines_and_a_closing_line(tmp_path):
    d = tmp_path / "r"
    run(RunConfig(budget=24, params={"mu": 12, "lambda_": 6}), d, progress=False, evaluate=toy_evaluate, log_file=True)
    lines = (d / "run.log").read_text().splitlines()
    gens = [x for x in lines if "e2r.runs.run: generation" in x]
    assert len(gens) == 3 and "generation 0: 12 rollouts" in gens[0] and "rollouts/s" in gens[0]
    assert "AC " in gens[0] and "GC " in gens[0] and "successes " in gens[0]
    assert any("first at rollout" in g for g in gens)  # the toy task succeeds within 24 rollouts
    assert "finished: 24 rollouts" in lines[-1]


def test_run_log_keeps_other_libraries_info_out(tmp_path):
    handler = run_mod._file_log(tmp_path)
    try:
        logging.getLogger("distributed.scheduler").info("chatter")
        logging.getLogger("distributed.worker").warning("a real warning")
        logging.getLogger("e2r.runs.run").info("ours")
    finally:
        logging.getLogger().removeHandler(handler)
        handler.close()
    text = (tmp_path / "run.log").read_text()
    assert "chatter" not in text and "a real warning" in text and "ours" in text


@pytest.mark.sim
def test_progress_bar_advances_per_rollout(tmp_path, monkeypatch):
    updates = []

    class Bar:
        def update(self, n):
            updates.append(n)

        def set_postfix(self, **kw):
            pass

        def close(self):
            pass

    monkeypatch.setattr(run_mod, "_progress", lambda *a: Bar())
    run(RunConfig(budget=3, params={"mu": 3, "lambda_": 1}), tmp_path / "r", progress=True, executor="serial")
    assert updates == [1, 1, 1]  # one step per rollout of the initial population, not one of 3


def test_progress_on_a_stderr_that_is_not_a_terminal_is_throttled(tmp_path, capsys):
    """capsys's stderr is not a terminal: a 40-generation run writes its bar 3 times (144 bytes), not at
    every generation (before: 84 updates, 7.2 kB; a 4,000-rollout run wrote 200 kB)."""
    import time

    from e2r.runs.run import RunConfig, run

    def slow(genomes):
        time.sleep(0.03)  # longer than tqdm's default 0.1 s between updates, over a few generations
        return toy_evaluate(genomes)

    run(RunConfig(budget=12 + 6 * 40, params={"mu": 12, "lambda_": 6}), tmp_path / "r", progress=True, evaluate=slow)
    err = capsys.readouterr().err
    updates = err.count("\r") + err.count("\n")
    assert "252/252" in err and updates <= 4 and len(err.encode()) < 600, (updates, len(err.encode()))
