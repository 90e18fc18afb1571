"""Running searches and keeping their results on disk.

* :mod:`e2r.runs.run`: the run loop (``e2r run``): budget, logs, checkpoints, exact resume, outputs;
* :mod:`e2r.runs.rundir`: what a run directory records about its simulated system, and the rule
  that refuses to mix systems;
* :mod:`e2r.runs.campaign`: robots x objects x algorithms x seeds (``e2r compare``);
* :mod:`e2r.runs.executors`: serial, process-pool and Dask evaluation of genome batches;
* :mod:`e2r.runs.storage`: numpy + JSON files, written atomically, read without pickle;
* :mod:`e2r.runs.repertoire`: a run's successes (``e2r.load_repertoire``);
* :mod:`e2r.runs.scores`: the robustness scores stored beside a repertoire, read back.
"""
