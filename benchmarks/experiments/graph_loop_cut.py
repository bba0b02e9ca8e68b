"""Experiment (issue 4): the loop cut's settings (``skeleton.loops.cut_loops_at_fronts``, adopted
with TURN 100, MEMORY 0.7, MAX_STEPS 8, MIN_COS 0.5, MIN_RADII 3) and the crossings step
(``skeleton.crossings.continue_crossings``, adopted with REACH 1, CROSS_COS 0.85): the
``LoopCut`` and ``Crossings`` settings of ``GraphConfig``.

Kruskal cuts every loop at its longest edge; where two roots touch that edge is as likely
on a root's own axis as at the contact. The loop cut grows a tree from the base that pays
TURN node spacings x (1 - cos turn) / 2 for each turn (each edge keeps MEMORY of the
arriving direction) and re-cuts each loop with more than MAX_STEPS nodes on either side
where that growth's fronts meet, if the growth went on there within acos(MIN_COS) and
the loop reaches MIN_RADII node radii from the new edge (0: no such test).
MIN_COS -1 re-cuts at every such edge; TURN 0 with the loop cut on is a plain
shortest-path growth. CROSSINGS 0 leaves out the crossings step; REACH and CROSS_COS are
its reach and least cos.

Usage: python benchmarks/experiments/graph_loop_cut.py TURN MEMORY MAX_STEPS MIN_COS MIN_RADII CROSSINGS
[REACH CROSS_COS] [val|test|known|one P1,P2]
[--set NAME=VALUE ...] (see _harness.py; the slack of 20 degrees of the earlier rows is
``--set straightness_slack_deg=20``). Measured results: docs/benchmarks.md.
"""

from _harness import ARGS, run
from rootscope.skeleton import Crossings, GraphConfig, LoopCut, SkeletonConfig

turn, memory, max_steps, min_cos, min_radii = (
    float(ARGS[0]),
    float(ARGS[1]),
    int(ARGS[2]),
    float(ARGS[3]),
    float(ARGS[4]),
)
crossings = ARGS[5] == "1"
rest = ARGS[6:]
reach, cross_cos = (
    (float(rest[0]), float(rest[1]))
    if crossings and len(rest) >= 2 and rest[0][0].isdigit()
    else (Crossings.reach, Crossings.min_cos)
)
rest = rest[2:] if crossings and len(rest) >= 2 and rest[0][0].isdigit() else rest
mode = rest[0] if rest else "val"
only = rest[1] if len(rest) > 1 else None


if __name__ == "__main__":
    params = {
        "turn": turn,
        "memory": memory,
        "max_steps": max_steps,
        "min_cos": min_cos,
        "min_radii": min_radii,
        "crossings": int(crossings),
    }
    if crossings:
        params.update(reach=reach, cross_cos=cross_cos)
    graph = GraphConfig(
        loops=LoopCut(True, turn, memory, max_steps, min_cos, min_radii),
        crossings=Crossings(enabled=crossings, reach=reach, min_cos=cross_cos),
    )
    run(mode, "loopcut", params, only, SkeletonConfig(graph=graph))
