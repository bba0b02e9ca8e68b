"""DirectionNet and LearnedDirectionProvider: shapes, invariances, rho's mean (issue 17)."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rootscope import synthetic  # noqa: E402
from rootscope.skeleton.directions import knn  # noqa: E402
from rootscope.skeleton.learned.config import NetConfig  # noqa: E402
from rootscope.skeleton.learned.model import DirectionNet, n_parameters  # noqa: E402
from rootscope.skeleton.learned.provider import LearnedDirectionProvider  # noqa: E402

# measured on the Y root below with random (non-zero-head) weights, float32 network:
# the largest 1 - |cos(R t(x), t(R x))| over all points was 8e-10 (an angle of 4e-5 rad)
# for seeds 0-4, and rho changed by at most 3.4e-5 relative; the bounds leave 100x / 6x.
ROTATION_TOL = 1e-7
RHO_ROTATION_RTOL = 2e-4


def _cloud(n=2000, seed=0):
    tree = synthetic.y_shape(length=60.0, lateral_length=30.0, radius=1.5, lateral_radius=1.0)
    return synthetic.sample_tube_surface(tree, n_points=n, noise=0.02, rng=seed)


def _random_weights(seed=0, **kw):
    """A network whose heads are not at their zero start (so the tests see the heads' work)."""
    torch.manual_seed(seed)
    net = DirectionNet(NetConfig(width=32, blocks=2, **kw))
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return net.eval()


def _provider(seed=0, **kw):
    return LearnedDirectionProvider(_random_weights(seed, **kw))


def _rotation(seed=1):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_default_network_has_a_few_hundred_thousand_parameters():
    assert 200_000 <= n_parameters(DirectionNet()) <= 2_000_000


def test_output_shapes_unit_tangents_and_rho_mean_one():
    pts = _cloud()
    _, nb = knn(pts, 12)
    t, rho = _provider().estimate(pts, nb)
    assert t.shape == (len(pts), 3) and rho.shape == (len(pts),)
    assert t.dtype == np.float64 and np.isfinite(t).all()
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-6)
    assert (rho > 0).all() and rho.mean() == pytest.approx(1.0, abs=1e-9)
    assert rho.std() > 0.01  # not a constant


def test_translation_leaves_both_outputs_unchanged():
    pts = _cloud()
    _, nb = knn(pts, 12)
    prov = _provider()
    t0, r0 = prov.estimate(pts, nb)
    t1, r1 = prov.estimate(pts + np.array([1234.5, -77.0, 40.0]), nb)
    assert np.abs(np.abs((t0 * t1).sum(1)) - 1).max() < 1e-5
    np.testing.assert_allclose(r1, r0, rtol=1e-4)


@pytest.mark.parametrize("seed", [0, 1])
def test_rotating_the_input_rotates_t_and_leaves_rho(seed):
    pts = _cloud(seed=seed)
    _, nb = knn(pts, 12)
    prov = _provider(seed)
    R = _rotation(seed + 10)
    t0, r0 = prov.estimate(pts, nb)
    t1, r1 = prov.estimate(pts @ R.T, nb)
    err = 1 - np.abs(((t0 @ R.T) * t1).sum(1))
    assert err.max() < ROTATION_TOL
    np.testing.assert_allclose(r1, r0, rtol=RHO_ROTATION_RTOL)


def test_untrained_heads_start_at_the_local_pca_axis():
    """Both heads' last layers start at zero: t is the PCA axis of the sample's neighbourhood."""
    pts = _cloud()
    net = DirectionNet(NetConfig(width=32, blocks=1, sample_fraction=1.0)).eval()
    x = torch.as_tensor(pts - pts.mean(0), dtype=torch.float32)
    _, nb = knn(pts, 12)
    with torch.no_grad():
        t, s = net(x, torch.as_tensor(nb))
    from rootscope.skeleton.directions import pca_tangents

    t_pca = pca_tangents(pts, nb)
    assert np.median(np.abs((t.numpy() * t_pca).sum(1))) > 0.999
    assert float(s.abs().max()) == 0.0


def test_chunked_pairs_give_the_same_result():
    pts = _cloud(1500)
    x = torch.as_tensor(pts - pts.mean(0), dtype=torch.float32)
    nb = torch.as_tensor(knn(pts, 12)[1])
    net = _random_weights()
    with torch.no_grad():
        t0, s0 = net(x, nb)
        net.cfg.chunk = 100
        t1, s1 = net(x, nb)
    assert torch.allclose(t0.abs(), t1.abs(), atol=1e-5) and torch.allclose(s0, s1, atol=1e-5)


def test_a_model_folder_without_weights_is_a_clear_error(tmp_path):
    from rootscope.errors import RootscopeError
    from rootscope.skeleton.directions import get_provider

    with pytest.raises(RootscopeError, match="no model.safetensors"):
        get_provider(f"learned:{tmp_path}")


def test_saved_weights_load_and_give_the_same_directions(tmp_path):
    from rootscope.skeleton.directions import get_provider
    from rootscope.skeleton.learned.provider import save_model

    net = _random_weights(3)
    save_model(net, tmp_path, {"what": "test"})
    pts = _cloud(1200)
    _, nb = knn(pts, 12)
    t0, r0 = LearnedDirectionProvider(net).estimate(pts, nb)
    t1, r1 = get_provider(f"learned:{tmp_path}").estimate(pts, nb)
    np.testing.assert_allclose(np.abs((t0 * t1).sum(1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(r1, r0, rtol=1e-6)


def test_wlbc_learned_is_wlbc_with_the_learned_provider():
    from rootscope.evaluation.skeleton import own_config

    cfg = own_config("wlbc-learned", 0.1)
    assert (cfg.method, cfg.provider) == ("wlbc", "learned")
    assert own_config("wlbc", 0.1).provider == "geometric"


# The shipped weights on the demo scan, recorded 2026-12-17 after the contraction's
# neighbour reach (issue 16; geometric gives 70 roots, 1612.5 mm; before it 71 roots, 1629.81
# mm, geometric 70, 1634.7); the truth has 73 roots, 1659.0 mm.
DEMO_LEARNED_ROOTS = 70
DEMO_LEARNED_TOTAL_LENGTH = 1632.34


def test_shipped_weights_reproduce_the_recorded_demo_result():
    import rootscope
    from rootscope.skeleton.learned.provider import SHIPPED

    assert (SHIPPED / "model.safetensors").stat().st_size < 10 * 2**20
    sk = rootscope.skeletonize(SHIPPED.parent / "demo_root.ply", directions="learned")
    assert sk.config.provider == "learned" and sk.contraction.tangents.shape == (len(sk.points), 3)
    assert sk.traits.root_count == DEMO_LEARNED_ROOTS
    assert sk.traits.total_length == pytest.approx(DEMO_LEARNED_TOTAL_LENGTH, rel=2e-3)


def test_cli_directions_learned_and_a_bad_name(tmp_path, capsys):
    from rootscope.cli import main
    from rootscope.io import write_point_cloud_ply

    scan = tmp_path / "comb.ply"
    write_point_cloud_ply(synthetic.sample_tube_surface(synthetic.comb(3), density=2.0, noise=0.03, rng=0), scan)
    assert main(["skeleton", str(scan), "--out", str(tmp_path / "o"), "--directions", "learned"]) == 0
    traits = json.loads((tmp_path / "o" / "comb.traits.json").read_text())
    assert traits["root_count"] == 4
    assert json.dumps(traits).count('"provider": "learned"') == 1
    assert main(["skeleton", str(scan), "--out", str(tmp_path / "p"), "--directions", "neural"]) == 2
    assert "--directions must be geometric, learned or learned:MODEL_DIR" in capsys.readouterr().err
