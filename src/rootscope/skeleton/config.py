"""Every setting of the skeleton path, as nested dataclasses with documented defaults.

``SkeletonConfig`` holds one config per stage; ``skeletonize`` records the one it ran with
(``Skeleton.config``), and so do ``traits.json`` and the benchmark report, so a result
never depends on a value that no config records. Lengths in the contraction and graph
settings are in units of ``h`` (the median nearest-neighbour spacing of the contraction's
input) or of a root's radius, as each field says, so the defaults hold for mm and cm alike.

An experiment is a config plus a script: ``dataclasses.replace`` a field, or pass
``rootscope.skeletonize(cloud, name=value)`` with any field name below (found in whichever
nested config holds it, see ``with_settings``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ..errors import RootscopeError

# the fewest points a cloud may have at any stage (below it there is no neighbourhood)
MIN_POINTS = 10


@dataclass
class CleanConfig:
    """Settings of cleaning (``skeleton.clean.clean``).

    Parameters
    ----------
    target_points : int, default 20000
        Voxel-downsample the cleaned cloud to about this many points before contraction.
    outlier_k : int, default 16
        Neighbours of the statistical outlier removal.
    outlier_std : float, default 3.0
        A point is an outlier when its mean distance to ``outlier_k`` neighbours exceeds
        the mean + ``outlier_std`` standard deviations (the PCL / Open3D rule).
    keep_largest : bool, default False
        Keep only the largest connected piece of the downsampled cloud.
    component_radius : float or None, default None
        Link distance of that filter (cloud units); None takes 3 voxel sizes.
    """

    target_points: int = 20000
    outlier_k: int = 16
    outlier_std: float = 3.0
    keep_largest: bool = False
    component_radius: float | None = None


@dataclass
class WLBCConfig:
    """Settings of the contraction (``skeleton.contract.contract``, paper eqs. 1-6).

    Parameters
    ----------
    k : int, default 12
        Neighbours per point in the fixed connectivity graph N(i).
    reach, reach_rank, reach_linearity : float, int, float, default 1.5, 4, 0.8
        Where a point's ``reach_rank + 2`` nearest neighbours lie on a line (PCA linearity
        >= ``reach_linearity``: a root thinner than the voxel), its neighbours farther than
        ``reach`` x the distance to its ``reach_rank``-th nearest are left out of N(i), so
        the k neighbours of a fine lateral do not reach into its parent and average it into
        the parent (on a line the k = 12 nearest span six spacings either way, on a surface
        two). ``reach`` 0 keeps all k everywhere. Issue 16, chosen on the val split.
    sigma_a : float, default 2.0
        Attraction kernel width of eq. (3), in units of h.
    sigma_c : float, default 4.0
        Contraction kernel width of eq. (4), in units of h.
    kappa : float, default 2.0
        Sensitivity to directional alignment exp(kappa |t_i^T t_j|) in eq. (3).
    mu : float, default 0.5
        Weight of the contraction Laplacian in eq. (1).
    alpha1 : float, default 1.0
        Weight of tr(S^T L S) in eq. (6) at the first iteration.
    alpha2 : float, default 1.0
        Weight of tr(S^T L^T L S) in eq. (6) at the first iteration.
    growth : float, default 2.0
        Factor applied to alpha1 and alpha2 after every iteration (Cao's s_L), so thick
        roots collapse in a few iterations while thin ones settle early.
    alpha_max : float, default 32.0
        Cap on alpha1 and alpha2: beyond it one step averages over so many neighbours
        that roots are pulled along their axis into their neighbours.
    eta, nu : float, default 0.2, 0.1
        Step sizes of the explicit update of eq. (5) (``solver="explicit"``).
    epsilon : float, default 0.005
        Stop when the total energy changes by less than this fraction (0.5 %) between
        iterations, once alpha has reached alpha_max (the energy is per point in units of
        h^2, so the rule is scale-free).
    max_iter : int, default 12
        Iteration cap.
    weights : {"wlbc", "uniform"}, default "wlbc"
        "uniform" gives plain Laplacian contraction (Cao et al. 2010) for the ablation.
    project_tangent : bool, default True
        Restrict each update to the plane normal to t_i, so roots contract onto their axis
        without retracting along it.
    damping_power : float, default 0.0
        The normal part of a move is scaled by (|d_normal| / |d|) ** damping_power, which
        damps moves that run mostly along t_i (0: no damping).
    solver : {"implicit", "explicit"}, default "implicit"
        Minimise eq. (6) per iteration, or take the explicit step of eq. (5).
    beta1, beta2 : float, default 0.1, 0.1
        Weights of the smoothness and connectivity terms in the total energy.
    anchor_weight, anchor_spread : float, default 10.0, 0.15
        A point whose neighbourhood has collapsed onto a line (spread across the axis
        below anchor_spread x h) is held by an attraction weight up to 1 + anchor_weight,
        so the large alphas that thick roots need do not drag finished thin ones into
        their parents. anchor_weight = 0 gives eq. (6) exactly.
    freeze_spread : float, default 0.0
        Alpha stops growing, point by point, once a point's neighbourhood is a thin tube
        (spread across its axis below freeze_spread x h): from then on its attraction
        weight grows with alpha (alpha / its alpha then), so its effective alpha stays
        where it was while thick roots go on collapsing. 0 turns it off. Issue 16.
    freeze_to : {"h", "first"}, default "h"
        What freeze_spread multiplies: the point spacing h, or the point's own spread
        after the first step (a neighbourhood that has shrunk to that share of it).
    freeze_k : int, default 0
        Neighbours of the spread that freeze_spread reads (0: the Laplacian's k). A wider
        neighbourhood spans a thick root's circumference, so its surface's streaks do not
        read as thin.
    alpha_radius : float, default 0.0
        Cap alpha per point at (alpha_radius x r_i / h)^2, r_i the point's local radius
        read from its first neighbourhood (spread / 0.7), held by the attraction weights
        as freeze_spread holds it: a step averages over about sqrt(alpha) neighbour
        spacings, so a root of radius r collapses by alpha ~ (r / h)^2 and a larger alpha
        diffuses short laterals into their parent. 0 turns it off. Issue 16.
    cg_tol, cg_maxiter : float, int, default 0.01, 200
        Relative tolerance and iteration cap of the block conjugate gradient.
    """

    k: int = 12
    reach: float = 1.5
    reach_rank: int = 4
    reach_linearity: float = 0.8
    sigma_a: float = 2.0
    sigma_c: float = 4.0
    kappa: float = 2.0
    mu: float = 0.5
    alpha1: float = 1.0
    alpha2: float = 1.0
    growth: float = 2.0
    alpha_max: float = 32.0
    eta: float = 0.2
    nu: float = 0.1
    epsilon: float = 0.005
    max_iter: int = 12
    weights: str = "wlbc"
    project_tangent: bool = True
    damping_power: float = 0.0
    solver: str = "implicit"
    beta1: float = 0.1
    beta2: float = 0.1
    anchor_weight: float = 10.0
    anchor_spread: float = 0.15
    freeze_spread: float = 0.0
    freeze_to: str = "h"
    freeze_k: int = 0
    alpha_radius: float = 0.0
    cg_tol: float = 1e-2
    cg_maxiter: int = 200

    @classmethod
    def lbc(cls, **kw: Any) -> WLBCConfig:
        """Plain Laplacian-based contraction (Cao et al. 2010): uniform weights, no direction."""
        base: dict[str, Any] = dict(
            weights="uniform", project_tangent=False, kappa=0.0, alpha1=0.0, alpha2=1.0, growth=2.0
        )
        base.update(kw)
        return cls(**base)


@dataclass
class Visibility:
    """The rule that says whether a root counts (truth and skeleton alike).

    A root is visible when its length is at least ``parent_radii`` x its parent's radius at
    the branching node (it protrudes beyond the parent's surface), at least
    ``resolutions`` x the scanner ``resolution``, and at least ``min_root_length``.

    Parameters
    ----------
    parent_radii : float, default 3.0
    resolutions : float, default 2.0
    resolution : float or None, default None
        Scanner resolution (cloud units); None takes the contraction input's voxel size.
    min_root_length : float, default 0.0
        Absolute floor on a root's length (cloud units).
    """

    parent_radii: float = 3.0
    resolutions: float = 2.0
    resolution: float | None = None
    min_root_length: float = 0.0


@dataclass
class BaseRule:
    """How the base (the top of the root system) is found (``skeleton.base.choose_base``).

    Every node in the top ``band`` of the height is a candidate; its thickness is the
    median radius of the nodes within ``arc`` x the height along the graph. Among the
    candidates at least ``thick`` x as thick as the thickest, the base is the one highest
    above the system's horizontal middle. ``thick`` was 0.8 until the contraction kept fine
    laterals (issue 16): the thickest stretch is then often a junction lower down, and a
    primary's top, measured thinner, fell out (pea control-0009: the base 6 cm down); 0.6
    chosen on val among 0.6-0.9 (LRA 0.969 / 0.946 -> 0.974 / 0.953).
    """

    band: float = 0.25
    arc: float = 0.05
    thick: float = 0.6


@dataclass
class LoopCut:
    """The re-cut of the spanning tree's large loops (``skeleton.loops.cut_loops_at_fronts``).

    Parameters
    ----------
    enabled : bool, default True
        False keeps the paper's plain MST.
    turn : float, default 100.0
        A full turn of the growth from the base costs this many node spacings of path.
    memory : float, default 0.7
        Share of the arriving direction each edge of the growth keeps.
    min_steps : int, default 8
        Loops with at most this many nodes on either side (the node lattice inside a thick
        root) keep Kruskal's cut.
    min_cos : float, default 0.5
        A loop is re-cut only where the growth went on within acos(min_cos) of its
        direction (a root going on, not a lateral leaving).
    min_radii : float, default 3.0
        Loops that stay within this many radii of the root above them (a junction blob)
        keep Kruskal's cut; 0 turns the test off.
    """

    enabled: bool = True
    turn: float = 100.0
    memory: float = 0.7
    min_steps: int = 8
    min_cos: float = 0.5
    min_radii: float = 3.0


@dataclass
class Pruning:
    """Smoothing, tip extension and spur pruning (``skeleton.prune.root_tree_graph``).

    Lengths are in radii of the parent (or of the tip's own root) unless noted.

    Parameters
    ----------
    smooth_iterations : int, default 10
        Laplacian smoothing passes over chain nodes (junctions and tips stay fixed).
    spur_margin : float, default 1.0
        Extra length, in node spacings, a tip branch needs beyond the visibility rule...
    spur_margin_radii : float, default 1.0
        ... capped at this many parent radii: a junction blob is about as long as its
        parent is thick, and on thin roots a whole node spacing would hide the short
        laterals that the visibility rule counts.
    min_spacings : float, default 2.0
        A tip branch shorter than this many node spacings is a spur whatever its parent's
        radius: on roots thinner than the node grid the visibility rule's floor (2 x the
        scanner resolution) is finer than the skeleton resolves, and a branch of one or two
        nodes there is as often a bump of the contraction as a root (issue 16: chosen on
        the val split, 1.5 / 2 / 2.5 / 3 spacings; 0 turns it off).
    apical_zone : float, default 2.0
        A root's unbranched apical zone, in multiples of the visibility limit: of two short
        terminal siblings that end close together, the shorter is a split tip.
    fork_spread_radii : float, default 2.5
        Two such siblings whose tips lie this close are one split tip.
    protrusion_radii : float, default 1.5
        A branch whose tip stays this close to its parent's nodes never left its tube.
    tip_extension_radii : float, default 1.5
        While judging spurs a tip may reach this much further (a junction blob must not
        grow into a root) ...
    final_extension_radii : float, default 4.0
        ... and a surviving tip then goes to the end of its own points, up to this much.
    """

    smooth_iterations: int = 10
    spur_margin: float = 1.0
    spur_margin_radii: float = 1.0
    min_spacings: float = 2.0
    apical_zone: float = 2.0
    fork_spread_radii: float = 2.5
    protrusion_radii: float = 1.5
    tip_extension_radii: float = 1.5
    final_extension_radii: float = 4.0


@dataclass
class Crossings:
    """Roots continued through a crossing (``skeleton.crossings.continue_crossings``).

    A lateral is hung from a tip instead of its junction when the junction lies within
    ``reach`` x (2 x the tip's radius + a node spacing) + 3 tip radii of the tip, its
    direction over ``arc_nodes`` nodes is within acos(``min_cos``) of the tip's, and it goes
    on the tip's root better, by ``margin`` in cos, than its junction's root.
    """

    enabled: bool = True
    reach: float = 1.0
    min_cos: float = 0.85
    arc_nodes: int = 6
    margin: float = 0.1


@dataclass
class GraphConfig:
    """Settings of graph construction and pruning (``skeleton.graph.build_skeleton_graph``).

    Parameters
    ----------
    node_spacing : float, default 2.5
        Grid size for grouping contracted points into nodes, in units of h.
    tau_d : float, default 3.0
        Edges of G_0 longer than tau_d x node_spacing are removed.
    tau_c : float, default 8.0
        Gap reconnection: largest gap bridged, in units of node_spacing.
    tau_t : float, default 0.7
        Gap reconnection: least |t_i^T t_j| between the two ends' directions.
    min_piece_nodes : int, default 4
        Gap reconnection only joins pieces with at least this many nodes (smaller ones are
        outliers that survived cleaning).
    visibility, base, loops, prune, crossings
        The nested settings above.
    """

    node_spacing: float = 2.5
    tau_d: float = 3.0
    tau_c: float = 8.0
    tau_t: float = 0.7
    min_piece_nodes: int = 4
    visibility: Visibility = field(default_factory=Visibility)
    base: BaseRule = field(default_factory=BaseRule)
    loops: LoopCut = field(default_factory=LoopCut)
    prune: Pruning = field(default_factory=Pruning)
    crossings: Crossings = field(default_factory=Crossings)


@dataclass
class RootsConfig:
    """Settings of the decomposition into roots (``skeleton.roots``).

    Parameters
    ----------
    straightness_slack_deg : float, default 30.0
        At a branching node, children whose turn is within this many degrees of the
        straightest one compete on length (20 until the loop cut: a primary leaving a
        junction 25 degrees off a shallow lateral lost to it, vicia_faba-nitrogen_deficit-0000).
    arc_radii, arc_edges : float, default 6.0, 6.0
        Directions at a branching node are read over this many radii of the root so far
        (its median radius over the last nodes) and at least ``arc_edges`` node spacings,
        to look past the junction blob.
    blob_radii, fit_radii : float, default 2.0, 2.0
        ``refine_junctions`` reads a lateral's axis from ``blob_radii`` to
        ``blob_radii + fit_radii`` parent radii along it, past the blob.
    window : int, default 30
        Parent nodes on either side of the old branching node searched for the new one.
    parent_ring_radii : (float, float), default (3.0, 7.0)
        The parent's own axis at a branching node is fitted through its nodes this many
        parent radii away on either side (the blob of a shallow lateral reaches along it).
    shallow_blob : float, default 2.0
        A shallow lateral's axis is read past ``shallow_blob`` x (r_parent + r_child) /
        sin(angle), where the two surfaces part.
    thin_ratio : float, default 0.0 (off; 0.6 is the setting the tests and docs describe)
        At a branching node, a child whose radius is below ``thin_ratio`` x the reference
        radius is clearly thinner and is a lateral, however long it is: of the children
        within the straightness slack, only those that match the radius compete on
        length. When all of those are thin, a matching child that turns at most
        ``bend_max_deg`` continues (a primary turned by a floor or a wall). 0 turns the
        radius test off (direction, then length, as before issue 16).
    radius_reference : str, default "own"
        The reference radius: the root's own above the node ("own"), or the smaller of it
        and the thickest child's ("min").
    bend_max_deg : float, default 90.0
        The largest turn of a matching child that takes over from thin straight ones.
    radius_window : float, default 2.0
        Radii are read past the junction blob: a child's as the median of its nodes from
        1 to ``1 + radius_window`` direction arcs along its longest path (from half its
        length when it is shorter than an arc), the root's own over the same arcs upstream.
    split_ratio : float, default 0.0
        A root whose median radius over ``split_window`` node spacings ahead of a node
        (past ``split_gap`` spacings) is below ``split_ratio`` x its median over the same
        spacings behind ends at the sharpest such drop; the thin rest becomes its lateral
        (a lateral whose parent's tip stub was pruned). 0: off.
    split_gap, split_window : float, default 2.0, 6.0
        The windows of ``split_ratio``, in node spacings.
    visible_tips : float, default 3.0
        After the junctions are refined, a lateral without laterals of its own that is
        shorter than this many parent radii at its branching node is dropped (the
        visibility rule's ``parent_radii``: it does not protrude). 0 keeps every root.
    join_gap : float, default 8.0
        A root the skeleton broke is joined back (``join_broken_roots``): a lateral whose
        first half passes within ``join_gap`` node spacings of the tip of another root,
        going on in its direction, becomes that root's continuation. 0: off.
    join_cos : float, default 0.8
        The lateral must go on within arccos(``join_cos``) of the tip's direction, both
        read over ``join_span`` nodes (the gap itself within 60 degrees of it).
    join_span : int, default 4
        Nodes over which the two directions are read.
    join_radii : float, default 1.0
        Only roots thinner than ``join_radii`` x the scanner resolution are joined (their
        cloud is a string of points, which the contraction breaks); 0 or a graph without a
        resolution: off.
    """

    straightness_slack_deg: float = 30.0
    arc_radii: float = 6.0
    arc_edges: float = 6.0
    blob_radii: float = 2.0
    fit_radii: float = 2.0
    window: int = 30
    parent_ring_radii: tuple = (3.0, 7.0)
    shallow_blob: float = 2.0
    thin_ratio: float = 0.0
    radius_reference: str = "own"
    bend_max_deg: float = 90.0
    radius_window: float = 2.0
    split_ratio: float = 0.0
    split_gap: float = 2.0
    split_window: float = 6.0
    visible_tips: float = 3.0
    join_gap: float = 8.0
    join_cos: float = 0.8
    join_span: int = 4
    join_radii: float = 1.0


@dataclass
class TraitsConfig:
    """Settings of the traits (``skeleton.traits.compute_traits``).

    Parameters
    ----------
    angle_arc_radii : float, default 8.0
        Branching angles are read as chords over this many parent radii from the branching
        node (capped at half the child's length), on the parent and on the child.
    """

    angle_arc_radii: float = 8.0


@dataclass
class SkeletonConfig:
    """All settings of ``skeletonize``; each stage's own config documents its fields.

    Parameters
    ----------
    up : sequence of 3 floats, default (0, 0, 1)
        Direction from the soil towards the shoot; the base is at the top along it.
    base_point : sequence of 3 floats or None
        Use the skeleton node nearest to this point as the base instead.
    method : {"wlbc", "lbc"}, default "wlbc"
        W-LBC, or plain Laplacian contraction (Cao et al. 2010) for the ablation.
    provider : str, default "geometric"
        Source of t_i and rho_i: "geometric" (local PCA, kNN density), "learned" (the
        network shipped in the package, needs torch) or "learned:MODEL_DIR".
    clean, contraction, graph, roots, traits
        The stages' settings; ``contraction`` None takes ``WLBCConfig()`` for "wlbc" and
        ``WLBCConfig.lbc()`` for "lbc" (``resolved`` fills it in).
    """

    up: tuple = (0.0, 0.0, 1.0)
    base_point: tuple | None = None
    method: str = "wlbc"
    provider: str = "geometric"
    clean: CleanConfig = field(default_factory=CleanConfig)
    contraction: WLBCConfig | None = None
    graph: GraphConfig = field(default_factory=GraphConfig)
    roots: RootsConfig = field(default_factory=RootsConfig)
    traits: TraitsConfig = field(default_factory=TraitsConfig)

    def resolved(self) -> SkeletonConfig:
        """Return this config with the contraction settings the method implies filled in."""
        if self.method not in ("wlbc", "lbc"):
            raise RootscopeError(f"unknown method {self.method!r}; valid: wlbc, lbc")
        if self.contraction is not None:
            return self
        return dataclasses.replace(self, contraction=WLBCConfig() if self.method == "wlbc" else WLBCConfig.lbc())

    def to_dict(self) -> dict:
        """Return the settings as plain JSON-ready data (what traits.json records)."""
        return _jsonable(dataclasses.asdict(self.resolved()))


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def _paths(cls, prefix=()) -> dict:
    """Map each field name of a config class (nested ones too) to its paths of field names."""
    out: dict = {}
    for f in dataclasses.fields(cls):
        out.setdefault(f.name, []).append(prefix + (f.name,))
        sub = _nested_type(f)
        if sub is not None:
            for name, paths in _paths(sub, prefix + (f.name,)).items():
                out.setdefault(name, []).extend(paths)
    return out


_CONFIGS = {
    c.__name__: c
    for c in (
        CleanConfig,
        WLBCConfig,
        Visibility,
        BaseRule,
        LoopCut,
        Pruning,
        Crossings,
        GraphConfig,
        RootsConfig,
        TraitsConfig,
        SkeletonConfig,
    )
}


def _nested_type(f):
    """The config class a field holds, or None; ``X | None`` and ``Optional[X]`` both give X.

    The annotations are strings (``from __future__ import annotations``), so the optional
    wrapper is stripped from the text in either spelling.
    """
    name = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
    name = name.replace("Optional[", "").rstrip("]")
    parts = [p.strip() for p in name.split("|") if p.strip() != "None"]
    return _CONFIGS.get(parts[0]) if len(parts) == 1 else None


def _replace_path(obj, path: tuple, value):
    if len(path) == 1:
        current = getattr(obj, path[0])
        if (
            isinstance(value, bool)
            and dataclasses.is_dataclass(current)
            and not isinstance(current, type)
            and hasattr(current, "enabled")
        ):
            value = dataclasses.replace(current, enabled=value)  # loops=False: the step off
        return dataclasses.replace(obj, **{path[0]: value})
    child = getattr(obj, path[0])
    if child is None:  # an unset contraction: start from what the method implies
        child = obj.resolved().contraction
    return dataclasses.replace(obj, **{path[0]: _replace_path(child, path[1:], value)})


def with_settings(config: SkeletonConfig | None = None, **settings) -> SkeletonConfig:
    """Return ``config`` (default ``SkeletonConfig()``) with settings replaced by field name.

    A name is a field of ``SkeletonConfig`` or of any config nested in it
    (``target_points=30000``, ``resolution=0.05``, ``turn=50``); a name held by more than
    one nested config must be given as a path (``graph__loops__turn=50``). A step that can
    be switched off takes a bool for its whole config (``loops=False``, ``crossings=False``).
    """
    cfg = config or SkeletonConfig()
    paths = _paths(SkeletonConfig)
    for name, value in settings.items():
        if "__" in name:
            path = tuple(name.split("__"))
        else:
            found = paths.get(name)
            if not found:
                raise RootscopeError(f"unknown skeleton setting {name!r}")
            if len(found) > 1:
                raise RootscopeError(
                    f"setting {name!r} is ambiguous; give one of " + ", ".join("__".join(p) for p in found)
                )
            path = found[0]
        cfg = _replace_path(cfg, path, value)
    return cfg
