"""Unsupervised training of DirectionNet through a differentiable W-LBC (paper eqs. 6, 8-10).

No truth is read: each step takes patches of training scans (cleaned and downsampled as
``skeletonize`` does, then the network's own subsample), predicts t_i and rho_i, runs
``unroll`` iterations of the contraction of eq. (6) with dense solves that autograd goes
through, and minimises

    L_total = L_W-LBC + beta1 L_smooth + beta2 L_conn                          (eq. 10)

- L_W-LBC (eq. 6): the energy ||S - X||^2 + a1 tr(S^T L S) + a2 tr(S^T L^T L S) of each
  unrolled iteration at its solution S, summed over iterations, per point in units of h^2.
  As in ``contract``: weights of eqs. (3)-(4) scaled to unit mean degree, each move
  projected normal to t_i, t_i re-estimated by PCA after the first iteration (so the
  learned t_i sets the first iteration, rho_i all of them), alpha growing by ``growth``.
- L_smooth (eq. 8): mean ||t_i - mean_j t_j||^2 with each t_j's sign aligned to t_i (t is
  an axis).
- L_conn (eq. 9): sum over the kNN pairs of |rho_i - rho_j| exp(-d_ij^2 / sigma_c^2),
  divided by the patch's point count so it does not grow with the patch.

The run folder holds ``config.json`` (every setting), ``history.json`` (losses per epoch,
wall time), ``checkpoint.pt`` (resumes after an interruption) and the latest model
(``model.safetensors`` + ``card.json``, what ``--directions learned`` loads).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from ...dataset import read_manifest
from ...errors import RootscopeError
from ...io import read_point_cloud
from ...types import PointCloud
from ..clean import clean
from ..config import CleanConfig, WLBCConfig
from ..contract import _pairs
from ..directions import knn
from .config import NetConfig, TrainConfig
from .model import K_DENSITY, DirectionNet, n_parameters
from .provider import save_model, subsample

CHECKPOINT = "checkpoint.pt"


# --------------------------------------------------------------------------- losses


def knn_density_t(x: torch.Tensor, nbrs: torch.Tensor) -> torch.Tensor:
    """Return 1 / (mean distance to the K_DENSITY nearest)^2 (the kNN density rho0)."""
    kd = min(K_DENSITY, nbrs.shape[1])
    return 1.0 / (x[nbrs[:, :kd]] - x[:, None]).norm(dim=2).mean(1).clamp_min(1e-6) ** 2


def pca_axes_t(x: torch.Tensor, nbrs: torch.Tensor) -> torch.Tensor:
    """Return the principal axis of each point's neighbourhood (itself plus nbrs), no gradient."""
    with torch.no_grad():
        q = torch.cat([x[:, None], x[nbrs]], dim=1)
        q = q - q.mean(1, keepdim=True)
        return torch.linalg.eigh(q.transpose(1, 2) @ q)[1][:, :, 2]


def dense_laplacian(n: int, i: torch.Tensor, j: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Return the dense D - W of symmetric pair weights w (eq. 2)."""
    L = torch.zeros(n, n, dtype=w.dtype, device=w.device)
    L = L.index_put((i, j), -w, accumulate=True).index_put((j, i), -w, accumulate=True)
    deg = torch.zeros(n, dtype=w.dtype, device=w.device).index_add(0, i, w).index_add(0, j, w)
    return L + torch.diag(deg)


def wlbc_loss(x, t, rho, i, j, nbrs, wcfg: WLBCConfig, unroll: int, plain: bool = False):
    """Return (L_W-LBC, contracted points) of ``unroll`` differentiable iterations of eq. (6).

    x is in units of h (so the kernel widths are sigma_a, sigma_c). ``plain``: Cao's LBC
    (uniform weights, no tangent projection, WLBCConfig.lbc's alphas).
    """
    n = len(x)
    eye = torch.eye(n, dtype=x.dtype, device=x.device)
    a1, a2 = (0.0, 1.0) if plain else (wcfg.alpha1, wcfg.alpha2)
    total = x.new_zeros(())
    tt = t
    for _ in range(unroll):
        d2 = ((x[i] - x[j]) ** 2).sum(1)
        if plain:
            w = torch.ones_like(d2)
        else:
            dens = 0.5 * (rho[i] + rho[j])
            wa = torch.exp(-d2 / wcfg.sigma_a**2) * dens * torch.exp(wcfg.kappa * (tt[i] * tt[j]).sum(1).abs())  # (3)
            wc = torch.exp(-d2 / wcfg.sigma_c**2) * dens  # (4)
            w = wa + wcfg.mu * wc  # (1)
        w = w * (n / (2.0 * w.sum()).clamp_min(1e-30))  # unit mean degree, as contract
        L = dense_laplacian(n, i, j, w)
        lx = L @ x
        rhs = -(a1 * lx + a2 * (L @ lx))
        d = torch.linalg.solve(eye + a1 * L + a2 * (L @ L), rhs)  # eq. (6)'s normal equations
        if not plain and wcfg.project_tangent:
            d = d - (d * tt).sum(1, keepdim=True) * tt
        s = x + d
        ls = L @ s
        total = total + (((s - x) ** 2).sum() + a1 * (s * ls).sum() + a2 * (ls * ls).sum()) / n
        x = s
        tt = pca_axes_t(x, nbrs)
        a1, a2 = min(a1 * wcfg.growth, wcfg.alpha_max), min(a2 * wcfg.growth, wcfg.alpha_max)
    return total, x


def smoothness_loss_t(t: torch.Tensor, i: torch.Tensor, j: torch.Tensor) -> torch.Tensor:
    """Return eq. (8) with each neighbour's axis flipped to agree with t_i."""
    n = len(t)
    sgn = torch.sign((t[i] * t[j]).sum(1)).detach()
    sgn = torch.where(sgn == 0, torch.ones_like(sgn), sgn)
    acc = torch.zeros_like(t).index_add(0, i, sgn[:, None] * t[j]).index_add(0, j, sgn[:, None] * t[i])
    cnt = torch.zeros(n, dtype=t.dtype, device=t.device).index_add(0, i, torch.ones_like(sgn))
    cnt = cnt.index_add(0, j, torch.ones_like(sgn))
    return ((t - acc / cnt.clamp_min(1)[:, None]) ** 2).sum(1).mean()


def connectivity_loss_t(x, rho, i, j, sigma: float) -> torch.Tensor:
    """Return eq. (9) per point: sum |rho_i - rho_j| exp(-d^2 / sigma^2) / N."""
    d2 = ((x[i] - x[j]) ** 2).sum(1)
    return ((rho[i] - rho[j]).abs() * torch.exp(-d2 / sigma**2)).sum() / len(x)


def patch_losses(model: DirectionNet, x: torch.Tensor, cfg: TrainConfig, wcfg: WLBCConfig) -> dict:
    """Return the loss terms of one patch (x: (P, 3) in units of h)."""
    nb_np = knn(x.detach().cpu().numpy().astype(np.float64), model.cfg.k)[1]
    nbrs = torch.as_tensor(nb_np, dtype=torch.long, device=x.device)
    pi, pj = _pairs(knn(x.detach().cpu().numpy().astype(np.float64), wcfg.k)[1])
    i = torch.as_tensor(pi, device=x.device)
    j = torch.as_tensor(pj, device=x.device)
    t, s = model(x, nbrs)
    rho = knn_density_t(x, nbrs) * torch.exp(s)
    rho = rho / rho.mean()
    lw, _ = wlbc_loss(x, t, rho, i, j, nbrs, wcfg, cfg.unroll, cfg.plain_lbc)
    ls = smoothness_loss_t(t, i, j)
    lc = connectivity_loss_t(x, rho, i, j, wcfg.sigma_c)
    total = lw + (cfg.beta1 * ls if cfg.smooth else 0.0) + (cfg.beta2 * lc if cfg.conn else 0.0)
    return {"total": total, "wlbc": lw, "smooth": ls, "conn": lc}


# --------------------------------------------------------------------------- data


class ScanPatches:
    """The network's input cloud of one scan (cleaned, downsampled, subsampled) and its patches."""

    def __init__(self, points: np.ndarray, net: NetConfig, target_points: int):
        pts = clean(PointCloud(points), CleanConfig(target_points=target_points)).points
        self.points = pts[subsample(len(pts), net)]
        dist, _ = knn(self.points, 1)
        self.h = float(np.median(dist[:, 0])) or 1.0
        self.tree = cKDTree(self.points)

    def patch(self, size: int, rng: np.random.Generator, rotate: bool) -> np.ndarray:
        """Return a (P, 3) patch around a random seed point, centred, in units of h."""
        seed = self.points[rng.integers(len(self.points))]
        k = min(size, len(self.points))
        idx = self.tree.query(seed, k=k)[1]
        p = (self.points[np.atleast_1d(idx)] - seed) / self.h
        if rotate:
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            p = p @ (q * np.sign(np.linalg.det(q))).T
        return p - p.mean(axis=0)


def training_scans(dataset, max_scans: int | None) -> list[Path]:
    """Return the scan files of the data set's training split (the manifest's ``scan`` column only).

    ``max_scans`` takes that many evenly spaced over the split (the manifest groups plants
    by species, so the first N would be one species).
    """
    dataset = Path(dataset)
    rows = [r for r in read_manifest(dataset) if r["split"] == "train"]
    if not rows:
        raise RootscopeError("no plants in split 'train'", dataset)
    if max_scans is not None and max_scans < len(rows):
        rows = [rows[i] for i in np.linspace(0, len(rows) - 1, max_scans).round().astype(int)]
    return [dataset / r["scan"] for r in rows]


# --------------------------------------------------------------------------- loop


def _settings(cfg: TrainConfig, net: NetConfig, wcfg: WLBCConfig) -> dict:
    return {"train": dataclasses.asdict(cfg), "net": dataclasses.asdict(net), "wlbc": dataclasses.asdict(wcfg)}


def _same_run(a: dict, b: dict) -> bool:
    """Two settings describe the same run when they differ at most in epochs, budget and device."""
    free = {"epochs", "budget_minutes", "device"}
    strip = lambda s: {**s, "train": {k: v for k, v in s["train"].items() if k not in free}}  # noqa: E731
    return strip(a) == strip(b)


def train_directions(
    dataset,
    out,
    cfg: TrainConfig | None = None,
    net: NetConfig | None = None,
    wlbc: WLBCConfig | None = None,
    progress: Callable | None = None,
    scans: list | None = None,
    command: str = "",
) -> dict:
    """Train DirectionNet on the training split of ``dataset``; return the history (as history.json).

    Resumes from ``out/checkpoint.pt`` when it exists (same settings, except epochs, budget
    and device). ``scans`` (point arrays) replaces the data set, for tests.
    """
    cfg = cfg or TrainConfig()
    net = net or NetConfig()
    wcfg = wlbc or WLBCConfig()
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise RootscopeError("--device cuda: no CUDA device is available to torch")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    settings = _settings(cfg, net, wcfg)
    torch.manual_seed(cfg.seed)
    model = DirectionNet(net).to(cfg.device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.lr_step, gamma=0.5)
    history: dict = {"epochs": [], "seconds": 0.0, "steps": 0, "parameters": n_parameters(model)}
    start = 0
    ck = out / CHECKPOINT
    if ck.exists():
        state = torch.load(ck, map_location=cfg.device, weights_only=False)
        if not _same_run(state["settings"], settings):
            raise RootscopeError("the checkpoint was made with other settings; use a new --out folder", ck)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        history, start = state["history"], state["epoch"]
        history["resumed"] = history.get("resumed", 0) + 1
    if command:
        history.setdefault("commands", []).append(command)
    (out / "config.json").write_text(json.dumps(settings, indent=2) + "\n")
    budget = cfg.budget_minutes
    spent = bool(history["epochs"]) and budget is not None and history["seconds"] >= 60.0 * budget
    if start >= cfg.epochs or spent:  # a finished run: nothing to resume
        history["stopped"] = "budget" if spent else "epochs"
        return history
    t_run = time.perf_counter()
    spent0 = history["seconds"]
    if scans is None:
        files = training_scans(dataset, cfg.max_scans)
        history["scans"] = [str(f) for f in files]
        data = [ScanPatches(read_point_cloud(f).points, net, cfg.target_points) for f in files]
    else:
        data = [ScanPatches(np.asarray(p, dtype=np.float64), net, cfg.target_points) for p in scans]
    over = False
    for epoch in range(start, cfg.epochs):
        rng = np.random.default_rng([cfg.seed, epoch])
        jobs = [s for s in rng.permutation(len(data)) for _ in range(cfg.patches_per_scan)]
        sums: dict = {}
        n_steps = 0
        model.train()
        for b in range(0, len(jobs), cfg.batch):
            opt.zero_grad()
            batch = [
                patch_losses(
                    model,
                    torch.as_tensor(data[s].patch(cfg.patch_points, rng, cfg.rotate), dtype=torch.float32).to(
                        cfg.device
                    ),
                    cfg,
                    wcfg,
                )
                for s in jobs[b : b + cfg.batch]
            ]
            loss = torch.stack([p["total"] for p in batch]).mean()
            loss.backward()
            opt.step()
            n_steps += 1
            for p in batch:
                for k, v in p.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach()) / len(batch)
            history["seconds"] = spent0 + time.perf_counter() - t_run
            if cfg.budget_minutes is not None and history["seconds"] >= 60.0 * cfg.budget_minutes:
                over = True
                break
        sched.step()
        history["steps"] += n_steps
        row = {"epoch": epoch + 1, "steps": n_steps, "seconds": round(history["seconds"], 2)}
        row.update({f"loss_{k}": v / max(n_steps, 1) for k, v in sums.items()})
        if over:
            row["partial"] = True
        history["epochs"].append(row)
        _save(out, model, opt, sched, history, epoch + 1, settings)
        if progress:
            progress(row)
        if over:
            break
    history["stopped"] = "budget" if over else "epochs"
    _save(out, model, opt, sched, history, len(history["epochs"]), settings)
    return history


def _save(out: Path, model, opt, sched, history: dict, epoch: int, settings: dict) -> None:
    tmp = out / (CHECKPOINT + ".tmp")
    state = {
        "model": model.state_dict(),
        "optimizer": opt.state_dict(),
        "scheduler": sched.state_dict(),
        "history": history,
        "epoch": epoch,
        "settings": settings,
    }
    torch.save(state, tmp)
    tmp.replace(out / CHECKPOINT)  # an interruption while writing leaves the previous one
    (out / "history.json").write_text(json.dumps(history, indent=2) + "\n")
    card = {
        "what": "DirectionNet weights for rootscope's learned direction/density provider",
        "training": "unsupervised: L_total = L_W-LBC + beta1 L_smooth + beta2 L_conn (paper eqs. 6, 8-10)",
        "settings": settings,
        "epochs_done": epoch,
        "steps": history["steps"],
        "seconds": round(history["seconds"], 1),
        "scans": len(history.get("scans", [])) or None,
        "commands": history.get("commands", []),
        "last_epoch": history["epochs"][-1] if history["epochs"] else None,
    }
    save_model(model, out, card)
