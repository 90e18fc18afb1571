"""``e2r view DIR``: one self-contained HTML page to look at and click through a repertoire.

The page is drawn by plotly (its plotly.js, about 4.8 MB, is embedded, so the page opens offline):
the table and the object (its visual mesh, decimated), every successful end-effector path up to
the first touch coloured by time from the start, and the first contact points on the object.
Check boxes filter by run and algorithm, a slider by robustness (when the runs have scores, see
:mod:`e2r.export.robustness`). A click on a path animates the robot's links (convex hulls of their
visual meshes) and the object through that grasp, re-run on the runs' own backend when the page was written
(``--animate N`` grasps, spread over the runs; the others show their path only).

``DIR`` is a run, or a campaign (``DIR/runs/<robot>/<object>/<algo>/s<seed>``, as ``e2r compare`` writes; pick one robot/object
pair with ``--robot`` and ``--object`` when it holds several).

For tests and scripts the page keeps ``window.e2rView`` (``ready``, ``drawnPaths()``,
``grasps``, ``animate(g)``) and mirrors it on ``<body>``: ``data-ready``, ``data-drawn-paths``,
``data-grasps``, ``data-traced-paths`` (paths in the plotted trace), ``data-errors`` (console errors and uncaught exceptions, counted). Opening it as
``page.html#grasp=G`` animates grasp ``G`` (its position in the page, runs in order) at once
(``&frame=F``: show frame F only); ``data-animated-frames`` is set when the animation ends.
``#robust=R&crit=C&algos=A,B`` sets the filters (robustness >= R on criterion C, algorithms A, B).
"""

from __future__ import annotations

import argparse
import html
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from e2r.errors import E2RError

PATH_POINTS = 24
"""Points kept per end-effector path (evenly spaced, the last one kept)."""
OBJECT_FACES = 1500
"""About this many triangles are kept of the object's mesh (vertex clustering)."""
ANIMATE_EVERY = 8
"""Control steps between animation frames."""


def _plotly():
    try:
        import plotly
        from plotly.offline import get_plotlyjs
    except ImportError:
        raise E2RError("e2r view needs plotly: pip install 'e2r[view]'") from None
    return plotly, get_plotlyjs


@dataclass
class RunEntry:
    """One run shown on the page."""

    path: Path
    label: str
    robot: str
    object: str
    algo: str
    seed: object
    rep: object
    backend: str = "pybullet"


def find_runs(d: Path) -> list[Path]:
    """``[d]`` for a run, or every run of a campaign (``d/<robot>/<object>/<algo>/s<seed>``)."""
    if not d.is_dir():
        raise E2RError(f"directory not found: {d}")
    if (d / "config.json").is_file():
        return [d]
    runs = sorted(p.parent for pattern in ("runs/*/*/*/s*/config.json", "*/*/*/s*/config.json") for p in d.glob(pattern))
    runs = [r for r in runs if (r / "repertoire.json").is_file()]
    if not runs:
        raise E2RError(f"{d} is neither a run (no config.json) nor a campaign with finished runs "
                       "(runs/<robot>/<object>/<algo>/s<seed>/repertoire.npz); give a run or campaign directory")
    return runs


def load_runs(d: Path, robot: str | None = None, obj: str | None = None) -> list[RunEntry]:
    """The runs of ``d`` on one robot/object pair, with their repertoires."""
    from e2r.export import load_run

    entries = []
    for p in find_runs(d):
        r, o, backend, cfg, rep = load_run(p)
        run = cfg.get("run", {})
        rel = p.relative_to(d).parts if p != d else (p.name,)
        # a campaign's runs/<robot>/<object>/<algo>/s<seed>: the page is of one pair, so <algo>/s<seed>
        label = "/".join(rel[-2:]) if len(rel) >= 4 else "/".join(rel)
        entries.append(RunEntry(p, label, r, o, str(run.get("algo", "?")), run.get("seed"), rep, backend))
    pairs = sorted({(e.robot, e.object) for e in entries})
    if robot is not None or obj is not None:
        entries = [e for e in entries if (robot is None or e.robot == robot) and (obj is None or e.object == obj)]
        if not entries:
            raise E2RError(f"no run in {d} on robot {robot or 'any'} with object {obj or 'any'}; it holds "
                           + ", ".join(f"{a}/{b}" for a, b in pairs))
    elif len(pairs) > 1:
        raise E2RError(f"{d} holds runs on {len(pairs)} robot/object pairs ("
                       + ", ".join(f"{a}/{b}" for a, b in pairs) + "); pick one with --robot R --object O")
    backends = sorted({e.backend for e in entries})
    if len(backends) > 1:
        raise E2RError(f"the runs in {d} were simulated with {' and '.join(backends)}; a page re-runs its grasps in "
                       "one backend: give a directory whose runs share one")
    return entries


# ------------------------------------------------------------------------------------------------
# geometry
def _transform(v: np.ndarray, pose) -> np.ndarray:
    from e2r.outcome import quat_matrix

    return v @ quat_matrix(pose[3:]).T + np.asarray(pose[:3])


def _box(dims) -> tuple[np.ndarray, np.ndarray]:
    """A box of full extents ``dims`` (m) centred on the origin: 8 vertices, 12 triangles."""
    h = np.asarray(dims, np.float64) / 2.0
    v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64) * h
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], np.int64)
    return v, f


def _hull(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull (vertices, outward triangles) of a point cloud, via scipy."""
    from scipy.spatial import ConvexHull

    h = ConvexHull(v)
    used = np.unique(h.simplices)
    remap = -np.ones(len(v), np.int64)
    remap[used] = np.arange(len(used))
    faces = remap[h.simplices]
    verts = v[used]
    centre = verts.mean(axis=0)
    for k, (a, b, c) in enumerate(faces):  # orient outward
        if np.dot(np.cross(verts[b] - verts[a], verts[c] - verts[a]), verts[a] - centre) < 0:
            faces[k] = (a, c, b)
    return verts, faces


def decimate(v: np.ndarray, f: np.ndarray, target_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation to about ``target_faces`` triangles (for display only)."""
    if len(f) <= target_faces:
        return v, f
    extent = float(np.max(v.max(0) - v.min(0))) or 1.0
    cell = extent / 8.0
    for _ in range(12):
        keys = np.floor((v - v.min(0)) / cell).astype(np.int64)
        _, cluster, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        cluster = cluster.reshape(-1)
        nv = np.zeros((len(counts), 3))
        np.add.at(nv, cluster, v)
        nv /= counts[:, None]
        nf = cluster[f]
        nf = nf[(nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])]
        _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)
        nf = nf[np.sort(first)]
        if len(nf) >= target_faces * 0.6:
            break
        cell /= 1.35
    used = np.unique(nf)
    remap = -np.ones(len(nv), np.int64)
    remap[used] = np.arange(len(used))
    return nv[used], remap[nf]


def _shape_mesh(vs, hull: bool, target: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Mesh of one pybullet visual shape (``getVisualShapeData`` row) in its link frame."""
    from e2r.assets.meshes import read_mesh

    geom, dims, fname, lpos, lorn = vs[2], vs[3], vs[4].decode(errors="replace"), vs[5], vs[6]
    if geom == 3:  # box: dims are full extents
        v, f = _box(dims)
    elif geom in (2, 4, 7):  # sphere / cylinder / capsule: a box around it is enough here
        r = dims[1] if geom != 2 else dims[0]
        length = dims[0] if geom != 2 else 2 * r
        v, f = _box((2 * r, 2 * r, length if geom != 2 else 2 * r))
    elif geom == 5 and fname and Path(fname).suffix.lower() in (".obj", ".stl"):
        try:
            v, f = read_mesh(Path(fname))
        except E2RError:
            return None
        v = v * np.asarray(dims, np.float64)
        if hull:
            v, f = _hull(v)
        else:
            v, f = decimate(v, f, target)
    else:
        return None
    return _transform(v, tuple(lpos) + tuple(lorn)), f


def scene_geometry(world) -> dict:
    """Table, object (in its link frame) and robot links (convex hulls, per link frame) for the page."""
    from e2r._pybullet import pb

    c = world.cid
    out: dict = {"table": [], "object": None, "links": []}
    for vs in pb.getVisualShapeData(world.table, physicsClientId=c):  # the table top and legs, fixed
        link = vs[1]
        if link == -1:
            pose = pb.getBasePositionAndOrientation(world.table, physicsClientId=c)
        else:
            ls = pb.getLinkState(world.table, link, physicsClientId=c)
            pose = (ls[4], ls[5])
        m = _shape_mesh(vs, False, 12)
        if m is not None:
            out["table"].append((_transform(m[0], tuple(pose[0]) + tuple(pose[1])), m[1]))
    parts = [m for m in (_shape_mesh(vs, False, OBJECT_FACES) for vs in pb.getVisualShapeData(world.obj, physicsClientId=c))
             if m is not None]
    if parts:
        out["object"] = _merge(parts)
    by_link: dict[int, list] = {}
    for vs in pb.getVisualShapeData(world.robot, physicsClientId=c):
        m = _shape_mesh(vs, True, 0)
        if m is not None:
            by_link.setdefault(vs[1], []).append(m)
    out["links"] = [(link + 1, _merge(ms)) for link, ms in sorted(by_link.items())]  # row 0 of link_frames = base
    return out


def _merge(parts) -> tuple[np.ndarray, np.ndarray]:
    vs, fs, off = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.vstack(vs), np.vstack(fs)


def object_link_pose(world, com_pose: np.ndarray) -> np.ndarray:
    """(n, 7) object model (link) frames from (n, 7) centre-of-mass frames."""
    from e2r._pybullet import pb

    local = pb.getDynamicsInfo(world.obj, -1, physicsClientId=world.cid)[3:5]
    inv = pb.invertTransform(local[0], local[1])
    rows = []
    for p in com_pose:
        pos, orn = pb.multiplyTransforms(p[:3].tolist(), p[3:].tolist(), inv[0], inv[1])
        rows.append(tuple(pos) + tuple(orn))
    return np.asarray(rows)


# ------------------------------------------------------------------------------------------------
# the page
def _thin(n: int, k: int) -> np.ndarray:
    """About ``k`` indices spread over ``0..n-1``, the first and the last included."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(np.int64))


def _spread(runs: list[RunEntry], n: int) -> set[tuple[int, int]]:
    """Up to ``n`` (run, grasp) pairs taken round-robin over the runs, evenly within each run."""
    orders = [list(_thin(len(e.rep), min(len(e.rep), max(1, n)))) for e in runs]  # evenly within each run
    out: set[tuple[int, int]] = set()
    k = 0
    while len(out) < n and any(k < len(o) for o in orders):
        for r, o in enumerate(orders):
            if k < len(o) and len(out) < n:
                out.add((r, int(o[k])))
        k += 1
    return out


def build_view(d: str | os.PathLike, out: str | os.PathLike | None = None, animate: int = 30,
               robot: str | None = None, obj: str | None = None, force: bool = True) -> dict:
    """Write the page for the run or campaign ``d`` (default ``d/view.html``); returns a summary.

    ``animate``: how many grasps are re-run to animate the robot on a click (0: none).
    """
    from e2r.export import check_output
    from e2r.export.robustness import robustness_scores
    from e2r.export.trajectory import drawing_world, link_frames, record_grasp
    from e2r.physics.task import make_task
    from e2r.runs.rundir import warn_if_other_system

    _, get_plotlyjs = _plotly()
    d = Path(d)
    runs = load_runs(d, robot, obj)
    total = sum(len(e.rep) for e in runs)
    if total == 0:
        raise E2RError(f"the repertoire{'s' if len(runs) > 1 else ''} in {d} {'are' if len(runs) > 1 else 'is'} "
                       "empty: no successful grasp to show; run longer (e2r run --resume DIR --budget N)")
    out = Path(out) if out is not None else d / "view.html"
    if animate < 0:
        raise E2RError(f"--animate must be >= 0 grasps, got {animate}")
    check_output(out, force=force)
    t0 = time.perf_counter()
    task = make_task(runs[0].robot, runs[0].object, sim=runs[0].backend)
    if animate:  # animations re-run grasps: say once when the runs were made on another system
        now = task.describe()
        for e in runs:
            if (e.robot, e.object) == (runs[0].robot, runs[0].object) and \
                    warn_if_other_system(e.path, now, "the animated grasps are"):
                break
    world = view = task.world
    try:
        view = drawing_world(world)  # PyBullet: the world itself; MuJoCo: a PyBullet world it is mirrored into
        dt = task.sim.time_step * task.robot.sim_steps_per_control
        geo = scene_geometry(view)
        rest_link = object_link_pose(view, np.array([tuple(world.info.rest_position) + tuple(world.info.rest_orientation)]))[0]
        if view is not world:
            world.reset()
            world.mirror_into(view)  # the robot's home pose as the run's backend settled it
        home = link_frames(view)
        grasps, criteria = [], set()
        animated = _spread(runs, animate)
        anim: dict[str, dict] = {}
        for r, e in enumerate(runs):
            rep = e.rep
            scores = robustness_scores(e.path, len(rep))
            criteria.update(scores)
            for i in range(len(rep)):
                p = rep.path(i).astype(np.float64)
                keep = _thin(len(p), PATH_POINTS)
                cp = _transform(np.asarray(rep.contact_point[i], np.float64)[None], rest_link)[0]
                g = {"run": r, "i": i, "p": np.round(p[keep], 4).tolist(), "t": np.round(keep * dt, 3).tolist(),
                     "c": np.round(cp, 4).tolist(), "tt": int(rep.t_touch[i]),
                     "rob": {k: (None if np.isnan(v[i]) else round(float(v[i]), 3)) for k, v in scores.items()}}
                if (r, i) in animated:
                    rec = record_grasp(world, rep.genome[i], index=i, stored_t_touch=int(rep.t_touch[i]),
                                       links_every=ANIMATE_EVERY, view=view)
                    frames = _thin(len(rec.state_time), len(rec.state_time))[::ANIMATE_EVERY]
                    if frames[-1] != len(rec.state_time) - 1:
                        frames = np.append(frames, len(rec.state_time) - 1)
                    objp = object_link_pose(view, rec.object_pose[frames])
                    g["a"] = len(anim)
                    anim[str(len(anim))] = {"L": np.round(rec.link_poses, 4).tolist(), "O": np.round(objp, 4).tolist(),
                                            "T": np.round(rec.state_time[frames], 3).tolist(), "ok": rec.reproduced}
                grasps.append(g)
    finally:
        if view is not world:
            view.close()
        task.close()
    lo, hi = _bounds(geo, rest_link, home, grasps, anim)
    doc = {
        "range": [np.round(lo, 3).tolist(), np.round(hi, 3).tolist()],
        "title": f"e2r repertoire: {runs[0].robot} + {runs[0].object}",
        "runs": [{"label": e.label, "algo": e.algo, "seed": e.seed, "n": len(e.rep)} for e in runs],
        "grasps": grasps, "criteria": sorted(criteria), "dt": dt, "anim": anim,
        "table": [_mesh_doc(v, f) for v, f in geo["table"]],
        "object": None if geo["object"] is None else _mesh_doc(*_place(geo["object"], rest_link)),
        "objectLocal": None if geo["object"] is None else _mesh_doc(*geo["object"]),
        "links": [{"row": row, **_mesh_doc(v, f)} for row, (v, f) in geo["links"]],
        "home": np.round(home, 4).tolist(),
    }
    page = _page(doc, get_plotlyjs())
    tmp = out.with_name(out.name + ".partial")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(out)
    return {"out": str(out), "runs": len(runs), "paths": total, "animated": len(anim), "bytes": out.stat().st_size,
            "wall_s": round(time.perf_counter() - t0, 2)}


def _bounds(geo, rest_link, home, grasps, anim) -> tuple[np.ndarray, np.ndarray]:
    """World box (m) holding the table, the object, the robot's link origins and every path."""
    pts = [v for v, _ in geo["table"]] + [home[:, :3]]
    if geo["object"] is not None:
        pts.append(_transform(geo["object"][0], rest_link))
    pts += [np.asarray(g["p"]).reshape(-1, 3) for g in grasps]
    pts += [np.asarray(a["L"])[..., :3].reshape(-1, 3) for a in anim.values()]
    allp = np.vstack(pts)
    return allp.min(0) - 0.15, allp.max(0) + 0.15


def _place(mesh, pose):
    return _transform(mesh[0], pose), mesh[1]


def _mesh_doc(v: np.ndarray, f: np.ndarray) -> dict:
    return {"v": np.round(v, 4).ravel().tolist(), "f": f.astype(np.int64).ravel().tolist()}


def _page(doc: dict, plotly_js: str) -> str:
    data = json.dumps(doc, separators=(",", ":")).replace("</", "<\\/")
    title = html.escape(doc["title"])
    return _TEMPLATE.replace("%TITLE%", title).replace("%PLOTLY%", plotly_js.replace("</script", "<\\/script")) \
        .replace("%DATA%", data)


_TEMPLATE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>%TITLE%</title>
<style>
body{font-family:system-ui,sans-serif;margin:0;display:flex;height:100vh;color:#222}
#side{width:270px;flex:none;box-sizing:border-box;padding:10px;overflow-y:auto;border-right:1px solid #ccc;font-size:13px}
#plot{flex:1;min-width:0;height:100vh}
h1{font-size:15px;margin:4px 0 8px}
fieldset{border:1px solid #ddd;margin:0 0 8px;padding:4px 8px;min-width:0}
label{display:block;white-space:nowrap;overflow:hidden;text-overflow:ellipsis}
#info{margin-top:8px;color:#444}
</style></head>
<body data-ready="0" data-errors="0">
<div id="side"><h1>%TITLE%</h1>
<div id="count"></div>
<fieldset><legend>Algorithm</legend><div id="algos"></div></fieldset>
<fieldset><legend>Run</legend><div id="runs"></div></fieldset>
<fieldset id="robbox"><legend>Robustness</legend>
<select id="crit"></select><br>
<input id="rob" type="range" min="0" max="1" step="0.05" value="0"> &ge; <span id="robv">0</span>
<label><input id="unscored" type="checkbox" checked> grasps without a score</label></fieldset>
<div id="info">Click a path to animate its grasp.</div>
</div>
<div id="plot"></div>
<script>
(function(){var n=0;function bump(){n++;document.body.setAttribute('data-errors',String(n));}
window.addEventListener('error',bump);window.addEventListener('unhandledrejection',bump);
var ce=console.error;console.error=function(){bump();return ce.apply(console,arguments);};})();
</script>
<script>%PLOTLY%</script>
<script id="e2r-data" type="application/json">%DATA%</script>
<script>
(function(){
var D=JSON.parse(document.getElementById('e2r-data').textContent);
var gd=document.getElementById('plot');
var algos=[...new Set(D.runs.map(r=>r.algo))];
var onRun=D.runs.map(()=>true), onAlgo={}; algos.forEach(a=>onAlgo[a]=true);
function boxes(el,items,cb,empty){items.forEach(function(it,k){var l=document.createElement('label');
 var c=document.createElement('input');c.type='checkbox';c.checked=true;c.onchange=function(){cb(k,c.checked);redraw();};
 if(empty&&empty[k]){c.checked=false;c.disabled=true;l.style.opacity='0.45';l.title='no grasp found';}
 l.appendChild(c);l.appendChild(document.createTextNode(' '+it));el.appendChild(l);});}
boxes(document.getElementById('algos'),algos,function(k,v){onAlgo[algos[k]]=v;},
 algos.map(a=>D.runs.every(r=>r.algo!==a||r.n===0)));
boxes(document.getElementById('runs'),D.runs.map(r=>r.label+' ('+r.n+')'),function(k,v){onRun[k]=v;},D.runs.map(r=>r.n===0));
var crit=document.getElementById('crit'),rob=document.getElementById('rob'),uns=document.getElementById('unscored');
if(!D.criteria.length){document.getElementById('robbox').style.display='none';}
D.criteria.forEach(function(c){var o=document.createElement('option');o.value=c;o.text=c;crit.appendChild(o);});
[crit,rob,uns].forEach(function(el){el.oninput=el.onchange=function(){document.getElementById('robv').textContent=rob.value;redraw();};});
function mesh(m,color,opacity,name){var v=m.v,f=m.f,x=[],y=[],z=[],i=[],j=[],k=[];
 for(var a=0;a<v.length;a+=3){x.push(v[a]);y.push(v[a+1]);z.push(v[a+2]);}
 for(var b=0;b<f.length;b+=3){i.push(f[b]);j.push(f[b+1]);k.push(f[b+2]);}
 return {type:'mesh3d',x:x,y:y,z:z,i:i,j:j,k:k,color:color,opacity:opacity,flatshading:true,name:name,hoverinfo:'skip',showlegend:false};}
function quat(q,p){var x=q[0],y=q[1],z=q[2],w=q[3];return [
 (1-2*(y*y+z*z))*p[0]+2*(x*y-z*w)*p[1]+2*(x*z+y*w)*p[2],
 2*(x*y+z*w)*p[0]+(1-2*(x*x+z*z))*p[1]+2*(y*z-x*w)*p[2],
 2*(x*z-y*w)*p[0]+2*(y*z+x*w)*p[1]+(1-2*(x*x+y*y))*p[2]];}
function placed(local,pose){var v=local.v,x=[],y=[],z=[];for(var a=0;a<v.length;a+=3){
 var r=quat(pose.slice(3),[v[a],v[a+1],v[a+2]]);x.push(r[0]+pose[0]);y.push(r[1]+pose[1]);z.push(r[2]+pose[2]);}return [x,y,z];}
function robotXYZ(frames){var x=[],y=[],z=[];D.links.forEach(function(l){var p=placed(l,frames[l.row]);
 x.push.apply(x,p[0]);y.push.apply(y,p[1]);z.push.apply(z,p[2]);});return [x,y,z];}
var robotFaces=(function(){var i=[],j=[],k=[],off=0;D.links.forEach(function(l){for(var b=0;b<l.f.length;b+=3){
 i.push(l.f[b]+off);j.push(l.f[b+1]+off);k.push(l.f[b+2]+off);}off+=l.v.length/3;});return [i,j,k];})();
var traces=[],T_PATH,T_CONTACT,T_ROBOT,T_OBJ;
D.table.forEach(function(m){traces.push(mesh(m,'#a0784a',1.0,'table'));});
if(D.object){T_OBJ=traces.length;traces.push(mesh(D.object,'#d04040',0.9,'object'));}
var h=robotXYZ(D.home);T_ROBOT=traces.length;
traces.push({type:'mesh3d',x:h[0],y:h[1],z:h[2],i:robotFaces[0],j:robotFaces[1],k:robotFaces[2],color:'#8aa6c8',
 opacity:0.55,flatshading:true,name:'robot',hoverinfo:'skip',showlegend:false});
T_PATH=traces.length;traces.push({type:'scatter3d',mode:'lines',x:[],y:[],z:[],customdata:[],name:'end-effector paths',
 line:{width:3,color:[],colorscale:'Viridis',cmin:0,cmax:1,showscale:true,colorbar:{title:{text:'time (s)'},len:0.6}},
 hovertemplate:'grasp %{customdata}<extra></extra>',connectgaps:false,showlegend:false});
T_CONTACT=traces.length;traces.push({type:'scatter3d',mode:'markers',x:[],y:[],z:[],customdata:[],name:'first contacts',
 marker:{size:2.5,color:'#111'},hovertemplate:'grasp %{customdata} first contact<extra></extra>',showlegend:false});
var tmax=0;D.grasps.forEach(function(g){tmax=Math.max(tmax,g.t[g.t.length-1]||0);});tmax=tmax||1;
var shown=[];
function visible(g){if(!onRun[g.run]||!onAlgo[D.runs[g.run].algo])return false;
 if(!D.criteria.length)return true;var s=g.rob[crit.value];if(s===null||s===undefined)return uns.checked;
 return s>=parseFloat(rob.value);}
function redraw(){var x=[],y=[],z=[],c=[],cd=[],cx=[],cy=[],cz=[],ccd=[];shown=[];
 D.grasps.forEach(function(g,gi){if(!visible(g))return;shown.push(gi);var lab=D.runs[g.run].label+' #'+g.i;
  g.p.forEach(function(p,k){x.push(p[0]);y.push(p[1]);z.push(p[2]);c.push(g.t[k]);cd.push(gi);});
  x.push(null);y.push(null);z.push(null);c.push(0);cd.push(-1);
  cx.push(g.c[0]);cy.push(g.c[1]);cz.push(g.c[2]);ccd.push(gi);});
 var u={x:[x,cx],y:[y,cy],z:[z,cz],customdata:[cd,ccd],'line.color':[c,undefined],'line.cmax':[tmax,undefined]};
 Plotly.restyle(gd,u,[T_PATH,T_CONTACT]);
 document.getElementById('count').textContent=shown.length+' of '+D.grasps.length+' grasps shown';
 document.body.setAttribute('data-drawn-paths',String(shown.length));
 var xs=gd.data[T_PATH].x,nn=0;for(var q=0;q<xs.length;q++)if(xs[q]===null)nn++;  // paths in the plotted trace
 document.body.setAttribute('data-traced-paths',String(nn));}
var timer=null;
function animate(gi,stop){var g=D.grasps[gi];if(timer){clearInterval(timer);timer=null;}
 var info=document.getElementById('info');var lab=D.runs[g.run].label+' grasp '+g.i+' (first touch at step '+g.tt+')';
 if(g.a===undefined){info.textContent=lab+': path only (re-write the page with a larger --animate to animate it)';return false;}
 var A=D.anim[String(g.a)],f=0;info.textContent=lab+(A.ok?'':' - the re-run did not reproduce it');
 function show(k){var r=robotXYZ(A.L[k]);var upd={x:[r[0]],y:[r[1]],z:[r[2]]};var idx=[T_ROBOT];
  if(D.objectLocal){var o=placed(D.objectLocal,A.O[k]);upd.x.push(o[0]);upd.y.push(o[1]);upd.z.push(o[2]);idx.push(T_OBJ);}
  Plotly.restyle(gd,upd,idx);info.textContent=lab+': t = '+A.T[k].toFixed(2)+' s';}
 if(stop!==undefined){show(Math.min(stop,A.L.length-1));return true;}  // one frame (#grasp=G&frame=F)
 timer=setInterval(function(){show(f);f++;
  if(f>=A.L.length){clearInterval(timer);timer=null;document.body.setAttribute('data-animated-frames',String(f));}},60);
 return true;}
var R=D.range,ext=[0,1,2].map(function(a){return R[1][a]-R[0][a];}),big=Math.max.apply(null,ext);
function ax(a,t){return {title:{text:t},range:[R[0][a],R[1][a]],autorange:false};}
var layout={margin:{l:0,r:0,t:0,b:0},showlegend:false,uirevision:'keep',
 scene:{aspectmode:'manual',aspectratio:{x:ext[0]/big,y:ext[1]/big,z:ext[2]/big},
 xaxis:ax(0,'x (m)'),yaxis:ax(1,'y (m)'),zaxis:ax(2,'z (m)'),
 camera:{eye:{x:0.85,y:-0.85,z:0.45},center:{x:0,y:0,z:-0.05}}}};
Plotly.newPlot(gd,traces,layout,{responsive:true,displaylogo:false}).then(function(){
 var hs=location.hash,hm;  // #robust=0.5&crit=osdr&algos=e2r,random: set the filters (scripts, tests)
 if((hm=/crit=([\w-]+)/.exec(hs)))crit.value=hm[1];
 if((hm=/robust=([\d.]+)/.exec(hs))){rob.value=hm[1];document.getElementById('robv').textContent=rob.value;}
 if((hm=/algos=([\w,-]*)/.exec(hs))){var want=hm[1].split(',');algos.forEach(function(a,k){onAlgo[a]=want.indexOf(a)>=0;
  document.getElementById('algos').querySelectorAll('input')[k].checked=onAlgo[a];});}
 redraw();gd.on('plotly_click',function(ev){var p=ev.points&&ev.points[0];if(!p)return;var gi=p.customdata;
  if(gi!==undefined&&gi>=0)animate(gi);});
 window.e2rView={ready:true,grasps:D.grasps.length,drawnPaths:function(){
  var xs=gd.data[T_PATH].x,n=0;for(var q=0;q<xs.length;q++)if(xs[q]===null)n++;return n;},animate:animate,traces:function(){return gd.data.length;}};
 document.body.setAttribute('data-grasps',String(D.grasps.length));
 document.body.setAttribute('data-ready','1');
 var m=/grasp=(\d+)/.exec(location.hash),st=/frame=(\d+)/.exec(location.hash);
 if(m)animate(parseInt(m[1]),st?parseInt(st[1]):undefined);});
})();
</script></body></html>
"""


# ------------------------------------------------------------------------------------------------
# command line
def add_view_parser(sub) -> None:
    """Add the ``view`` subcommand."""
    vp = sub.add_parser("view", help="write one self-contained HTML page to explore a run or a campaign",
                        description="Table, object, every successful end-effector path (coloured by time) and first "
                                    "contact point; filters by run, algorithm and robustness; a click animates the "
                                    "robot through the grasp. Opens offline (plotly.js is embedded).")
    vp.add_argument("dir", metavar="DIR", help="run directory, or campaign directory (runs/<robot>/<object>/<algo>/s<seed>)")
    vp.add_argument("--out", metavar="PAGE.html", default=None, help="the page (default DIR/view.html)")
    vp.add_argument("--animate", type=int, default=30, metavar="N",
                    help="grasps re-run so that a click animates them (default 30, spread over the runs; 0: none)")
    vp.add_argument("--robot", default=None, help="campaign with several robots: the robot to show")
    vp.add_argument("--object", default=None, help="campaign with several objects: the object to show")
    vp.add_argument("--assets", default=None,
                    help="asset folder(s) with model files and packs, ':'-separated (default: $E2R_ASSETS)")
    vp.set_defaults(func=_cmd_view)


def _cmd_view(args: argparse.Namespace) -> int:
    from e2r.export import _set_assets

    _set_assets(args.assets)
    res = build_view(args.dir, args.out, animate=args.animate, robot=args.robot, obj=args.object)
    print(json.dumps(res), flush=True)
    return 0
