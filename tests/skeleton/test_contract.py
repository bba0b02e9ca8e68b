"""W-LBC: eq. (6) solved implicitly agrees with eq. (5) for small steps; contraction reaches the axis."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rootscope import synthetic
from rootscope.skeleton.contract import (
    LaplacianPattern,
    WLBCConfig,
    _freeze,
    _pairs,
    contract,
    explicit_step,
    implicit_step,
    laplacians,
    weighted_laplacian,
)
from rootscope.skeleton.directions import GeometricProvider, knn


@pytest.fixture(scope="module")
def tube():
    tree = synthetic.single_root(length=60.0, radius=1.0)
    return tree, synthetic.sample_tube_surface(tree, density=4.0, noise=0.02, rng=0)


def _setup(points, cfg):
    dist, nbrs = knn(points, cfg.k)
    h = float(np.median(dist[:, 0]))
    i, j = _pairs(nbrs)
    t, rho = GeometricProvider().estimate(points, nbrs)
    return LaplacianPattern(len(points), i, j), t, rho, h


def test_laplacian_rows_sum_to_zero_and_matrix_is_symmetric(tube):
    _, pts = tube
    cfg = WLBCConfig()
    pat, t, rho, h = _setup(pts, cfg)
    L = weighted_laplacian(pts, pat, t, rho, h, cfg)
    assert abs(L - L.T).max() < 1e-12
    assert np.abs(np.asarray(L.sum(axis=1))).max() < 1e-9
    assert L.diagonal().mean() == pytest.approx(1.0)


def test_implicit_step_matches_explicit_eq5_for_small_steps(tube):
    _, pts = tube
    cfg = WLBCConfig()
    pat, t, rho, h = _setup(pts, cfg)
    La, Lc = laplacians(pts, pat, t, rho, h, cfg)
    tau = 1e-3
    # eq. (5) with eta = tau, nu = tau * mu is x - tau (La + mu Lc) x; eq. (6) with a1 = tau, a2 = 0
    ex = explicit_step(pts, La, Lc, tau, tau * cfg.mu)
    im = implicit_step(pts, La + cfg.mu * Lc, tau, 0.0, tol=1e-10, maxiter=500)
    move = np.linalg.norm(ex - pts, axis=1).mean()
    assert move > 0
    assert np.linalg.norm(ex - im, axis=1).mean() < 0.01 * move


def test_contraction_moves_surface_points_onto_the_axis(tube):
    tree, pts = tube
    axis = cKDTree(np.linspace([0, 0, 0], [0, 0, -60], 2000))
    before = np.median(axis.query(pts)[0])
    c = contract(pts)
    after = np.median(axis.query(c.points)[0])
    assert before == pytest.approx(1.0, abs=0.05)
    assert after < 0.15 * before


def test_tangent_projection_keeps_the_root_from_shrinking(tube):
    _, pts = tube
    full = contract(pts)
    plain = contract(pts, WLBCConfig(project_tangent=False))
    span = lambda p: p[:, 2].max() - p[:, 2].min()  # noqa: E731
    assert span(full.points) > span(plain.points)
    assert span(full.points) > 0.95 * span(pts)


def test_stopping_rule_applies_once_alpha_has_saturated(tube):
    _, pts = tube
    cfg = WLBCConfig(epsilon=1e9, max_iter=20, alpha1=1.0, alpha2=1.0, alpha_max=8.0, growth=2.0)
    c = contract(pts, cfg)
    # alphas 1, 2, 4, 8: the energy test is first allowed at the 4th iteration
    assert c.converged and c.iterations == 4 and len(c.energy) == 4
    never = contract(pts, WLBCConfig(epsilon=0.0, max_iter=7))
    assert not never.converged and never.iterations == 7


def test_plain_lbc_option_uses_uniform_weights(tube):
    _, pts = tube
    cfg = WLBCConfig.lbc()
    assert cfg.weights == "uniform" and not cfg.project_tangent
    c = contract(pts, cfg)
    assert c.iterations >= 1 and np.isfinite(c.points).all()


def test_geometric_and_linearity_losses_are_zero_for_an_ideal_contraction(tube):
    from rootscope.skeleton.contract import geometric_loss, linearity_loss

    tree, pts = tube
    axis = pts.copy()
    axis[:, :2] = 0.0  # every surface point moved straight onto the axis
    _, nbrs = knn(pts, 12)
    assert geometric_loss(axis, pts, inside_radius=np.full(len(pts), 1.2)) == 0.0  # radius 1 + 10 sd of noise
    assert geometric_loss(axis + [3.0, 0, 0], pts, inside_radius=np.full(len(pts), 1.2)) > 1.0
    assert linearity_loss(axis, nbrs) < 0.05 < linearity_loss(pts, nbrs)


def test_pair_terms_equal_the_plain_expressions(tube):
    from rootscope.skeleton.contract import _pair_dot

    _, pts = tube
    _, nbrs = knn(pts, 12)
    i, j = _pairs(nbrs)
    t = GeometricProvider().estimate(pts, nbrs)[0]
    # the same sums in the same order: equal to the last bit, not only close
    assert np.array_equal(_pair_dot(pts, i, j, difference=True), ((pts[i] - pts[j]) ** 2).sum(1))
    assert np.array_equal(_pair_dot(t, i, j), (t[i] * t[j]).sum(1))


def test_covariances_match_numpy(tube):
    from rootscope.skeleton.directions import _covariances

    _, pts = tube
    _, nbrs = knn(pts, 12)
    c = _covariances(pts, nbrs)
    for u in (0, 17, len(pts) - 1):
        q = pts[np.r_[u, nbrs[u]]]
        assert np.allclose(c[u], np.cov(q.T, bias=True) * len(q), rtol=1e-12, atol=1e-14)


def test_plausibility_reuses_the_contractions_neighbours(tube):
    import dataclasses

    from rootscope.skeleton.plausibility import LINEARITY_K, _linearity

    _, pts = tube
    con = contract(pts)
    assert con.neighbors is not None and con.neighbors.shape[1] >= LINEARITY_K
    assert _linearity(con) == _linearity(dataclasses.replace(con, neighbors=None))


def test_alpha_held_per_point_keeps_a_short_lateral_that_the_full_schedule_pulls_into_its_parent():
    # five laterals 3 parent radii long and half as thick: the growing alpha that the parent
    # needs averages them into it; holding alpha where a neighbourhood is already a thin
    # tube (freeze_spread) leaves a contracted point along more of them
    tree = synthetic.comb(5, length=60.0, lateral_length=3.0, radius=1.0, lateral_radius=0.5, angle=80.0, step=0.25)
    pts = synthetic.sample_tube_surface(tree, density=6.0, noise=0.02, rng=0)
    parent = cKDTree(tree.roots[0].points)
    lateral = np.concatenate([r.points for r in tree.roots[1:]])
    beyond = lateral[parent.query(lateral)[0] > 2.0]

    def kept(cfg):
        c = contract(pts, cfg).points
        return np.mean(cKDTree(c).query(beyond)[0] < 0.5), np.median(parent.query(c)[0])

    assert WLBCConfig().freeze_spread == 0.0  # off by default: measured, not adopted (docs/benchmarks.md)
    default, held = kept(WLBCConfig()), kept(WLBCConfig(freeze_spread=0.5))
    assert held[0] >= default[0] + 0.15
    # read on the Laplacian's 12 neighbours the hold also stops the thick parent collapsing;
    # read on 32 (a span of its circumference) it keeps the laterals and the parent collapses
    wide = kept(WLBCConfig(freeze_spread=0.6, freeze_to="first", freeze_k=32))
    assert held[1] > default[1] + 0.1
    assert wide[0] >= default[0] + 0.15 and wide[1] < default[1] + 0.05


def test_a_point_is_held_at_the_alpha_where_its_neighbourhood_first_became_thin():
    cfg = WLBCConfig(freeze_spread=0.5)
    frozen_at = np.full(3, np.inf)
    # h = 1: the first point is thin at alpha 2, the others not yet
    w = _freeze(None, frozen_at, np.array([0.2, 0.8, 0.9]), 1.0, 2.0, 4.0, cfg)
    np.testing.assert_allclose(w, [2.0, 1.0, 1.0])  # alpha 4 against its 2: weight 2
    # later the second becomes thin at alpha 8; the first keeps its alpha 2 even if it thickens
    w = _freeze(None, frozen_at, np.array([0.9, 0.1, 0.9]), 1.0, 8.0, 16.0, cfg)
    np.testing.assert_allclose(frozen_at, [2.0, 8.0, np.inf])
    np.testing.assert_allclose(w, [8.0, 2.0, 1.0])
    # an anchor above the hold wins; off (0) returns the anchor as it is
    anchor = np.array([11.0, 1.0, 1.0])
    np.testing.assert_allclose(_freeze(anchor, frozen_at, np.zeros(3), 1.0, 8.0, 16.0, cfg), [11.0, 2.0, 2.0])
    assert _freeze(anchor, frozen_at, np.zeros(3), 1.0, 8.0, 16.0, WLBCConfig()) is anchor
