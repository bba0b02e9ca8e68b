"""Where the true laterals that no predicted root follows went (issue 16), and four rules tried.

    python benchmarks/experiments/lost_laterals.py diagnose DATASET SPECIES [--split test] [--tight FRAC]
    python benchmarks/experiments/lost_laterals.py sweep CONTRACTIONS.pkl RULE ... [--workers N]
    python benchmarks/experiments/lost_laterals.py picture DATASET PLANT_ID OUT.png

``diagnose`` runs the default wlbc skeleton (with its debug record) on every plant of SPECIES
in the split. Each predicted root is matched to the true root that most of its second half
lies on (within 2 x the true radius or 2 x the scanner resolution); a true lateral that no
predicted root is matched to is *lost*. Of its centre line beyond 1.5 parent radii from its
start, where half or more lies near (the same tolerance) the first of these, it went:

- ``along another root``: the final skeleton, as part of another predicted root; ``... its
  parent's`` counts those where that root is matched to the lateral's own parent;
- ``pruned or cut``: the unpruned spanning tree (the spur rule or the loop cut removed it);
- ``lost in the graph``: the contracted points;
- ``lost in the contraction``: none of them.

It also prints the share of the species' true laterals that *hug their parent* (the median
distance of their centre line from the parent's is under 2 parent radii) and quantiles of
the laterals' insertion angle (their first 0.2 against the parent's axis) and their median
radius over their parent's. With ``--tight FRAC``, per where the laterals went ("found" for
those matched), the median share of their centre line within FRAC x their own radius of the
contracted points, of the graph's nodes and of the final skeleton: how close each stage
came to their own axis.

``picture`` draws windows around up to six of one plant's lost laterals (``picture``'s doc).

``sweep`` scores rules on cached contractions (``graph_sweep.py cache``) and prints
graph_sweep's score line and the median predicted / true count per species. A rule replaces
a function of the library for the run (the workers fork after it is installed):

- ``default``: nothing replaced.
- ``straight:COS:NODES``: a tip branch shorter than the visibility limit (and not under its
  floor) is kept when it is the straightest continuation of one of its junction's other arms
  (the root above it or a child), within acos(COS), directions over NODES nodes: the end of
  a root that another root crosses.
- ``upstream:STAT:N``: the parent radius the spur rule reads is STAT (``median``, ``min``,
  ``q25``) of the N nodes above the junction (the library: the median of the junction and
  the 3 above it).
- ``offset:NODES[:THICK]``: a tip branch's length is measured from its parent's axis: the
  junction's distance from the chord between the node NODES above it and the node NODES
  down its straightest other child is added; with THICK only for a branch whose median node
  radius is at least THICK x the parent radius.
- ``main``: the crossings step never moves the child of a junction that carries the longest
  path below it (the way the junction's own root goes on).

After a ``;``, ``with_settings`` names as graph_sweep's (``main;graph__crossings__reach=2.0``).
"""

import inspect
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import graph_sweep as GS
import rootscope.skeleton.crossings as X
import rootscope.skeleton.prune as P
from diag_count import dense
from graph_sweep import pop_option, pop_workers
from rootscope import load
from rootscope.dataset import load_truth, read_manifest
from rootscope.evaluation.skeleton import own_config
from rootscope.skeleton import compute_traits, skeletonize
from rootscope.skeleton.arrays import unit
from rootscope.skeleton.tree import up_path

# --------------------------------------------------------------------------- diagnose


def _samples(ttree, step=0.005):
    q, ids, rad = [], [], []
    for r in ttree.roots:
        d = dense(r.points, step)
        q.append(d)
        ids.append(np.full(len(d), r.id))
        rad.append(np.full(len(d), float(np.median(r.radii))))
    return np.vstack(q), np.concatenate(ids), np.concatenate(rad)


def _matches(sk, ttree, res):
    """Return {predicted root id: the true root id most of its second half lies on, or -1}."""
    q_all, ids, rad = _samples(ttree)
    kd = cKDTree(q_all)
    out = {}
    for p in sk.tree.roots:
        q = dense(p.points, 0.005)
        d, i = kd.query(q[len(q) // 2 :])
        ok = d <= np.maximum(2 * rad[i], 2 * res)
        out[p.id] = int(np.bincount(ids[i][ok]).argmax()) if ok.mean() >= 0.5 else -1
    return out


def hugging(ttree) -> tuple:
    """Return (the true laterals whose centre line lies a median < 2 parent radii from the
    parent's, every lateral's insertion angle in degrees: its first 0.2 against the parent's
    axis over 0.1 either side of where it starts, every lateral's median radius / its
    parent's)."""
    by = ttree.by_id()
    out, angles, thick = [], [], []
    parents: dict = {}  # parent id -> its dense centre line and tree, built once per parent
    for r in ttree.roots:
        if r.parent < 0:
            continue
        parent = by[r.parent]
        if r.parent not in parents:
            pts = dense(parent.points, 0.005)
            parents[r.parent] = (pts, cKDTree(pts))
        (pq, kd), q = parents[r.parent], dense(r.points, 0.005)
        if np.median(kd.query(q)[0]) < 2 * float(np.median(parent.radii)):
            out.append(r.id)
        k = int(kd.query(q[0])[1])
        axis = unit(pq[min(k + 20, len(pq) - 1)] - pq[max(k - 20, 0)])
        first = unit(q[min(40, len(q) - 1)] - q[0])
        angles.append(float(np.degrees(np.arccos(min(abs(float(axis @ first)), 1.0)))))
        thick.append(float(np.median(r.radii)) / float(np.median(parent.radii)))
    return out, angles, thick


def _beyond_parent(r, by):
    """Return points every 0.01 along true lateral r's centre line past 1.5 parent radii."""
    q = dense(r.points, 0.01)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    return q[s > 1.5 * float(np.median(by[r.parent].radii))]


def lost(sk, ttree, res, where: dict | None = None) -> Counter:
    """Return the lost true laterals of one skeleton by where they went (see the module doc);
    ``where`` (a dict) gets each lost lateral's id -> where it went."""
    by = ttree.by_id()
    match = _matches(sk, ttree, res)
    found = set(match.values())
    pts, pid = [], []
    for p in sk.tree.roots:
        d = dense(p.points, 0.01)
        pts.append(d)
        pid.append(np.full(len(d), p.id))
    final, final_id = np.vstack(pts), np.concatenate(pid)
    mst = sk.debug["mst"]
    layers = [
        ("along another root", cKDTree(final)),
        ("pruned or cut", cKDTree(np.vstack([dense(mst.nodes[[u, v]], 0.01) for u, v in mst.edges]))),
        ("lost in the graph", cKDTree(sk.contraction.points)),
    ]
    c: Counter = Counter()
    for r in ttree.roots:
        if r.parent < 0:
            continue
        c["laterals"] += 1
        if r.id in found:
            continue
        q = _beyond_parent(r, by)
        if not len(q):
            c["inside the parent"] += 1
            if where is not None:
                where[r.id] = "inside the parent"
            continue
        tol = max(2 * float(np.median(r.radii)), 2 * res)
        for name, kd in layers:
            d, i = kd.query(q)
            ok = d <= tol
            if ok.mean() >= 0.5:
                c[name] += 1
                if where is not None:
                    where[r.id] = name
                if name == "along another root":
                    host = match[int(np.bincount(final_id[i][ok]).argmax())]
                    c["... its parent's"] += host == r.parent
                break
        else:
            c["lost in the contraction"] += 1
            if where is not None:
                where[r.id] = "lost in the contraction"
    return c


def tightness(sk, ttree, where: dict, frac: float) -> dict:
    """Return {where a lateral went ("found" for the matched): [(share of its centre line
    beyond 1.5 parent radii within ``frac`` x its own radius of the contracted points, of
    the graph's nodes, of the final skeleton)]} for every true lateral."""
    by = ttree.by_id()
    layers = [
        cKDTree(sk.contraction.points),
        cKDTree(sk.debug["mst"].nodes),
        cKDTree(np.vstack([dense(r.points, 0.01) for r in sk.tree.roots])),
    ]
    out: dict = {}
    for r in ttree.roots:
        if r.parent < 0:
            continue
        q = _beyond_parent(r, by)
        if len(q):
            tol = frac * float(np.median(r.radii))
            row = tuple(float((kd.query(q)[0] <= tol).mean()) for kd in layers)
            out.setdefault(where.get(r.id, "found"), []).append(row)
    return out


def diagnose(dataset, species, *rest):
    rest = list(rest)
    split = pop_option(rest, "--split", "test")
    frac = pop_option(rest, "--tight")
    rows = [r for r in read_manifest(Path(dataset)) if r["species"] == species and r["split"] == split]
    tot: Counter = Counter()
    n_hug, angles, thick = 0, [], []
    tight: dict = {}
    for row in rows:
        folder = Path(dataset) / row["plant_id"]
        truth, ttree, res = load_truth(folder)
        sk = skeletonize(load(folder / "scan.ply"), own_config("wlbc", res), debug=True)
        where: dict = {}
        c = lost(sk, ttree, res, where)
        if frac is not None:
            for k, v in tightness(sk, ttree, where, float(frac)).items():
                tight.setdefault(k, []).extend(v)
        c["count"], c["true count"] = sk.traits.root_count, truth["root_count"]
        hug, ang, th = hugging(ttree)
        n_hug += len(hug)
        angles += ang
        thick += th
        tot += c
        print(f"{row['plant_id']}: {dict(c)}", flush=True)
    n_lost = sum(tot[k] for k in _WHERE)
    print(
        f"{species} ({split}, {len(rows)} plants): count {tot['count']} of {tot['true count']}; "
        f"{tot['laterals']} true laterals, {n_lost} lost: "
        + ", ".join(f"{k} {tot[k]}" for k in (*_WHERE, "... its parent's"))
        + f"; hugging their parent: {n_hug / max(tot['laterals'], 1):.2f} of the laterals; insertion angle "
        f"quantiles 0.1 / 0.25 / 0.5: {' / '.join(f'{a:.0f}' for a in np.quantile(angles, [0.1, 0.25, 0.5]))} degrees; "
        f"lateral / parent radius median {np.median(thick):.2f}"
    )
    for k, v in tight.items():
        m = np.median(np.array(v), axis=0)
        print(
            f"  {k} ({len(v)}): median share of the centre line within {frac} x its radius of the contracted "
            f"points {m[0]:.2f}, the graph's nodes {m[1]:.2f}, the final skeleton {m[2]:.2f}"
        )


def picture(dataset, plant_id, out):
    """Draw (x-z view) windows around up to 6 of one plant's lost laterals, those that went
    ``along another root`` first: the scan's points (grey), the true roots (wide, green; the
    lost lateral yellow) and the predicted roots (thin, one colour each)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(dataset) / plant_id
    truth, ttree, res = load_truth(folder)
    cloud = load(folder / "scan.ply")
    sk = skeletonize(cloud, own_config("wlbc", res), debug=True)
    where: dict = {}
    lost(sk, ttree, res, where)
    by = ttree.by_id()
    ids = sorted(where, key=lambda i: (where[i] != "along another root", i))[:6]
    fig, axes = plt.subplots(2, 3, figsize=(15, 10))
    pts = cloud.points
    for ax, rid in zip(axes.ravel(), ids, strict=False):
        r = by[rid]
        c = r.points.mean(axis=0)
        w = max(0.4, 0.75 * float(np.ptp(r.points, axis=0).max()))
        m = np.all(np.abs(pts - c) < w, axis=1)
        ax.plot(pts[m, 0], pts[m, 2], ".", ms=1, color="0.8")
        for t in ttree.roots:
            ax.plot(t.points[:, 0], t.points[:, 2], "-", lw=5, alpha=0.35, color="y" if t.id == rid else "tab:green")
        for p in sk.tree.roots:
            ax.plot(p.points[:, 0], p.points[:, 2], "-", lw=1.5, color=f"C{p.id % 10}")
        ax.set_xlim(c[0] - w, c[0] + w)
        ax.set_ylim(c[2] - w, c[2] + w)
        ax.set_aspect("equal")
        ax.set_title(f"true root {rid}: {where[rid]}", fontsize=10)
    for ax in axes.ravel()[len(ids) :]:
        ax.axis("off")
    fig.suptitle(f"{plant_id}: {sk.traits.root_count} roots (true {truth['root_count']}); x-z, cm", fontsize=12)
    fig.tight_layout()
    fig.savefig(out, dpi=70)
    print(f"{len(where)} lost laterals; {len(ids)} drawn -> {out}")


_WHERE = ("inside the parent", "along another root", "pruned or cut", "lost in the graph", "lost in the contraction")

# --------------------------------------------------------------------------- rules


def _patched(func, changes, **names):
    """Return ``func`` compiled again from its own source with each (old, new) of ``changes``
    made, in its module's namespace plus ``names``."""
    src = inspect.getsource(func)
    for old, new in changes:
        assert old in src, f"{func.__module__}.{func.__name__} changed: update this rule"
        src = src.replace(old, new)
    module = sys.modules[func.__module__]
    ns = dict(vars(module), **names)
    exec(compile(src, module.__file__, "exec"), ns)  # noqa: S102 - the library's own source, changed as above
    return ns[func.__name__]


def _down(T, child, m):
    """Return the node m - 1 steps down from ``child`` along its chain (fewer at a junction or tip)."""
    w = child
    for _ in range(m - 1):
        if len(T.children[w]) != 1:
            break
        w = T.children[w][0]
    return w


def _goes_straight(cos_min, m):
    def goes_straight(T, nodes, path, j) -> bool:
        arms = [_down(T, c, m) for c in T.children[j] if c != path[-1]]
        if T.parents[j] >= 0:
            arms.append(up_path(T.parents, j, m)[-1])
        if len(arms) < 2:
            return False
        out = [unit(nodes[a] - nodes[j]) for a in arms]
        own = unit(nodes[path[-min(m, len(path))]] - nodes[j])
        for k, d in enumerate(out):
            c = -float(d @ own)  # arm k comes into j along -d
            if c >= cos_min and all(-float(d @ e) < c for i, e in enumerate(out) if i != k):
                return True
        return False

    return goes_straight


def _upstream(stat, n):
    def upstream_radius(T, radii, junction, _n=3):
        vals, u = [], junction
        for _ in range(n):
            u = T.parents[u]
            if u < 0:
                break
            vals.append(float(radii[u]))
        if not vals:
            return float(radii[junction])
        v = sorted(vals)
        return {"min": v[0], "q25": v[len(v) // 4], "median": P._median(v)}[stat]

    return upstream_radius


_RADII: list = [None]


def _offset(m, thick):
    length_of = P._branch_length

    def branch_length(T, nodes, own, original, path, j, cap, radii=None):
        got = length_of(T, nodes, own, original, path, j, cap, radii)
        others = [_down(T, c, m) for c in T.children[j] if c != path[-1]]
        if T.parents[j] < 0 or not others:
            return got
        if thick > 0:
            r = _RADII[0]
            if P._median([float(r[u]) for u in path]) < thick * P._upstream_radius(T, r, j):
                return got
        a = nodes[up_path(T.parents, j, m)[-1]]
        up = unit(nodes[j] - a)
        b = nodes[max(others, key=lambda w: float(unit(nodes[w] - nodes[j]) @ up))]
        ab = b - a
        t = float(np.clip((nodes[j] - a) @ ab / max(float(ab @ ab), 1e-300), 0.0, 1.0))
        return got + float(np.linalg.norm(nodes[j] - (a + t * ab)))

    return branch_length


def _main_children(T, nodes) -> set:
    """Every junction's child with the longest path down to a tip."""
    below = np.zeros(len(nodes))
    main = set()
    for u in reversed(T.order):
        kids = T.children[u]
        if not kids:
            continue
        down = [below[c] + float(np.linalg.norm(nodes[c] - nodes[u])) for c in kids]
        below[u] = max(down)
        if len(kids) >= 2:
            main.add(kids[int(np.argmax(down))])
    return main


def _install(rule):
    kind, *args = rule.split(":")
    if kind == "default":
        return
    if kind == "straight":
        P._prune_spurs = _patched(
            P._prune_spurs,
            [
                (
                    "                length < limit\n",
                    "                (length < limit and not (length >= floor and _straight(T, nodes, path, j)))\n",
                )
            ],
            _straight=_goes_straight(float(args[0]), int(args[1])),
        )
    elif kind == "upstream":
        P._upstream_radius = _upstream(args[0], int(args[1]))
    elif kind == "offset":
        spurs = P._prune_spurs

        def prune_spurs(T, nodes, radii, *a, **kw):
            _RADII[0] = radii  # the node radii the rule reads, for the branch's own
            return spurs(T, nodes, radii, *a, **kw)

        P._branch_length = _offset(int(args[0]), float(args[1]) if len(args) > 1 else 0.0)
        P._prune_spurs = prune_spurs
    elif kind == "main":
        X.continue_crossings = _patched(
            X.continue_crossings,
            [
                (
                    "    kj = cKDTree(nodes[juncs])\n",
                    "    main = _main_children(T, nodes)\n    kj = cKDTree(nodes[juncs])\n",
                ),
                (
                    "                if c in anc or c in used:\n",
                    "                if c in anc or c in used or c in main:\n",
                ),
            ],
            _main_children=_main_children,
        )
    else:
        raise SystemExit(f"unknown rule {rule!r}")


_SAVED = (P._prune_spurs, P._upstream_radius, P._branch_length, X.continue_crossings)


def _restore():
    P._prune_spurs, P._upstream_radius, P._branch_length, X.continue_crossings = _SAVED


def _score(args):
    i, kw = args
    it = GS._ITEMS[i]
    cfg, _, tree = GS.item_tree(it, kw)
    p = compute_traits(tree, cfg.traits).to_dict()
    return it["plant_id"].split("-")[0], GS.scores(it, p), p["root_count"] / it["truth"]["root_count"]


def sweep(path, *rules):
    """Print, per ``RULE[;SETTINGS]`` (SETTINGS as graph_sweep's), the score line and the median
    predicted / true count per species."""
    rules = list(rules)
    workers = pop_workers(rules)
    GS._load(path)
    for text in rules:
        rule, _, settings = text.partition(";")
        _install(rule)
        try:  # the workers fork with the rule installed
            with ProcessPoolExecutor(workers) as ex:
                got = list(ex.map(_score, [(i, GS.setting(settings)) for i in range(len(GS._ITEMS))], chunksize=4))
        finally:
            _restore()
        by: dict = {}
        for species, _, ratio in got:
            by.setdefault(species, []).append(ratio)
        counts = " ".join(f"{k[:8]} {np.median(v):.2f}" for k, v in sorted(by.items()))
        print(f"{text}: {GS.score_line([g[1] for g in got])} | count {counts}", flush=True)


if __name__ == "__main__":
    {"diagnose": diagnose, "sweep": sweep, "picture": picture}[sys.argv[1]](*sys.argv[2:])
