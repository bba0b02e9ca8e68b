"""Unsupervised training of DirectionNet: the loss falls, the run resumes (issue 17)."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rootscope import synthetic  # noqa: E402
from rootscope.errors import RootscopeError  # noqa: E402
from rootscope.skeleton.config import WLBCConfig  # noqa: E402
from rootscope.skeleton.learned.config import NetConfig, TrainConfig  # noqa: E402
from rootscope.skeleton.learned.model import DirectionNet  # noqa: E402
from rootscope.skeleton.learned.provider import load_model  # noqa: E402
from rootscope.skeleton.learned.train import ScanPatches, patch_losses, train_directions  # noqa: E402

SMALL = NetConfig(width=32, blocks=1, groups=4)
QUICK = dict(patch_points=192, patches_per_scan=1, batch=1, target_points=4000, unroll=2)


def _scan(seed=0):
    tree = synthetic.y_shape(length=60.0, lateral_length=30.0, radius=1.5, lateral_radius=1.0)
    return synthetic.sample_tube_surface(tree, n_points=4000, noise=0.02, rng=seed)


def test_total_loss_decreases_on_a_synthetic_root_in_five_steps():
    torch.manual_seed(0)
    model = DirectionNet(SMALL)
    patch = ScanPatches(_scan(), SMALL, 4000).patch(160, np.random.default_rng(0), rotate=False)
    x = torch.as_tensor(patch, dtype=torch.float32)
    cfg, wcfg = TrainConfig(**QUICK), WLBCConfig()
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(6):
        opt.zero_grad()
        loss = patch_losses(model, x, cfg, wcfg)["total"]
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0] - 1e-3, losses


def test_plain_lbc_energy_does_not_depend_on_the_network():
    """Without W-LBC (the ablation), L_W-LBC has no gradient: only L_smooth, L_conn train."""
    torch.manual_seed(0)
    model = DirectionNet(SMALL)
    x = torch.as_tensor(ScanPatches(_scan(), SMALL, 4000).patch(128, np.random.default_rng(0), False))
    lw = patch_losses(model, x.float(), TrainConfig(**QUICK, plain_lbc=True), WLBCConfig())["wlbc"]
    assert not lw.requires_grad or all(
        g is None or float(g.abs().max()) == 0
        for g in torch.autograd.grad(lw, list(model.parameters()), allow_unused=True)
    )


def test_training_records_epochs_and_resumes_after_an_interruption(tmp_path):
    scans = [_scan(0), _scan(1)]
    cfg = TrainConfig(epochs=1, **QUICK)
    h1 = train_directions(None, tmp_path, cfg, SMALL, scans=scans)
    assert len(h1["epochs"]) == 1 and h1["epochs"][0]["steps"] == 2
    first = load_model(tmp_path)[0].state_dict()
    h2 = train_directions(None, tmp_path, TrainConfig(epochs=2, **QUICK), SMALL, scans=scans)
    assert [e["epoch"] for e in h2["epochs"]] == [1, 2] and h2["resumed"] == 1
    assert h2["epochs"][0] == h1["epochs"][0]  # the first epoch was not run again
    saved = json.loads((tmp_path / "history.json").read_text())
    assert saved["steps"] == 4 and saved["seconds"] >= h1["seconds"]
    assert json.loads((tmp_path / "config.json").read_text())["train"]["patch_points"] == 192
    second = load_model(tmp_path)[0].state_dict()
    assert any(not torch.equal(first[k], second[k]) for k in first)  # the second epoch trained


def test_resume_with_other_settings_is_refused(tmp_path):
    scans = [_scan(0)]
    train_directions(None, tmp_path, TrainConfig(epochs=1, **QUICK), SMALL, scans=scans)
    with pytest.raises(RootscopeError, match="other settings"):
        train_directions(None, tmp_path, TrainConfig(epochs=2, **{**QUICK, "unroll": 1}), SMALL, scans=scans)


def test_budget_stops_after_the_current_step(tmp_path):
    h = train_directions(None, tmp_path, TrainConfig(epochs=5, budget_minutes=0.0, **QUICK), SMALL, scans=[_scan()])
    assert h["stopped"] == "budget" and h["steps"] == 1 and h["epochs"][-1]["partial"]


def test_a_finished_run_is_not_trained_again(tmp_path):
    scans = [_scan()]
    h1 = train_directions(None, tmp_path, TrainConfig(epochs=1, budget_minutes=0.0, **QUICK), SMALL, scans=scans)
    h2 = train_directions(None, tmp_path, TrainConfig(epochs=1, budget_minutes=0.0, **QUICK), SMALL, scans=scans)
    assert h2["steps"] == h1["steps"] == 1 and h2["stopped"] == "budget"
