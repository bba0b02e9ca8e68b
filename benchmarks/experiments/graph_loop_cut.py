"""Experiment (issue 4): the loop cut's settings (``graph.cut_loops_at_fronts``, adopted
with TURN 100, MEMORY 0.7, MAX_STEPS 8, MIN_COS 0.5, MIN_RADII 3) and the crossings step
(``graph.continue_crossings``, adopted with REACH 1, CROSS_COS 0.85).

Kruskal cuts every loop at its longest edge; where two roots touch that edge is as likely
on a root's own axis as at the contact. The loop cut grows a tree from the base that pays
TURN node spacings x (1 - cos turn) / 2 for each turn (each edge keeps MEMORY of the
arriving direction) and re-cuts each loop with more than MAX_STEPS nodes on either side
where that growth's fronts meet, if the growth went on there within acos(MIN_COS) and
the loop reaches MIN_RADII node radii from the new edge (0: no such test).
MIN_COS -1 re-cuts at every such edge; TURN 0 with the loop cut on is a plain
shortest-path growth. CROSSINGS 0 leaves out the crossings step; REACH and CROSS_COS are
its reach and least cos.

Usage: python benchmarks/experiments/graph_loop_cut.py TURN MEMORY MAX_STEPS MIN_COS MIN_RADII CROSSINGS [REACH CROSS_COS] [val|test|known|one P1,P2]
(see _harness.py). Measured results: docs/benchmarks.md.
"""
import sys

from _harness import builder, run

import rootscope.graph as G

turn, memory, max_steps, min_cos, min_radii = (float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]),
                                                float(sys.argv[4]), float(sys.argv[5]))
crossings = sys.argv[6] == "1"
rest = sys.argv[7:]
reach, cross_cos = (float(rest[0]), float(rest[1])) if crossings and len(rest) >= 2 and rest[0][0].isdigit() \
    else (G.CROSS_REACH, G.CROSS_MIN_COS)
rest = rest[2:] if crossings and len(rest) >= 2 and rest[0][0].isdigit() else rest
mode = rest[0] if rest else "val"
only = rest[1] if len(rest) > 1 else None

# the pipeline's own steps (graph.finish_skeleton_graph) read these at call time
G.LOOP_TURN, G.LOOP_MEMORY, G.LOOP_MIN_STEPS, G.LOOP_MIN_COS, G.LOOP_MIN_RADII = \
    turn, memory, max_steps, min_cos, min_radii
G.CROSS_REACH, G.CROSS_MIN_COS = reach, cross_cos


if __name__ == "__main__":
    params = {"turn": turn, "memory": memory, "max_steps": max_steps, "min_cos": min_cos, "min_radii": min_radii,
              "crossings": int(crossings)}
    if crossings:
        params.update(reach=reach, cross_cos=cross_cos)
    run(builder(), mode, "loopcut", params, only, loop_cut=True, crossings=crossings)
