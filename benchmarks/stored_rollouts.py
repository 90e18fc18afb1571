"""Stored successes re-run on this e2r: how many still succeed, and how many bit for bit.

    python benchmarks/stored_rollouts.py CAMPAIGN_DIR

Every run of the campaign (``CAMPAIGN_DIR/runs/<robot>/<object>/<algo>/s<seed>``) has its
repertoire's genomes rolled out again on the run's backend by this e2r; a success is bit-identical
when it succeeds with the stored t_touch and b1. This is how a deliberate change of the simulated
system (a physics revision) is judged on stored rollouts; random rollouts: backend_parity.py.
Prints one line per run (stored, still successes, bit-identical), the totals per algorithm and overall.
"""
import sys, json, numpy as np
from pathlib import Path
from e2r import make_task, load_repertoire
root = Path(sys.argv[1])
tasks = {}
tot = succ = ident = 0
per = {}
for cfg in sorted(root.glob("runs/*/*/*/s*/config.json")):
    d = cfg.parent
    rep = load_repertoire(d)
    if not len(rep): continue
    run = json.loads(cfg.read_text())["run"]
    key = (run["robot"], run["object"], run.get("sim") or "pybullet")
    if key not in tasks: tasks[key] = make_task(key[0], key[1], sim=key[2])
    out = tasks[key].evaluate(np.asarray(rep.genome))
    same = out.success & (out.t_touch == rep.t_touch) & np.all(out.b1 == rep.b1, axis=1)
    a = d.relative_to(root / "runs").parts[2]
    s = per.setdefault(a, [0, 0, 0]); s[0] += len(rep); s[1] += int(out.success.sum()); s[2] += int(same.sum())
    tot += len(rep); succ += int(out.success.sum()); ident += int(same.sum())
    print(d.relative_to(root), len(rep), int(out.success.sum()), int(same.sum()), flush=True)
print("per algo (stored, still success, bit-identical):", per)
print(f"total {tot} stored, {succ} still succeed ({100*succ/tot:.1f} %), {ident} bit-identical")
