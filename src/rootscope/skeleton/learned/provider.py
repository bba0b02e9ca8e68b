"""LearnedDirectionProvider: t_i and rho_i from DirectionNet, behind the provider interface."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from ...errors import RootscopeError
from ..arrays import spacing
from ..directions import knn
from .config import NetConfig
from .model import K_DENSITY, DirectionNet

SHIPPED = Path(__file__).resolve().parents[2] / "data" / "directions"
WEIGHTS = "model.safetensors"
CARD = "card.json"


def subsample(n: int, cfg: NetConfig) -> np.ndarray:
    """Return the rows the network runs on: a fixed-seed random subset of ``sample_fraction``."""
    m = n if cfg.sample_fraction >= 1 else max(min(n, 4 * cfg.k), int(round(cfg.sample_fraction * n)))
    return np.sort(np.random.default_rng(0).permutation(n)[:m])


def network_input(points: np.ndarray, k: int, device="cpu"):
    """Return (x, nbrs, h): centred float32 positions in units of the median kNN spacing h."""
    p = np.asarray(points, dtype=np.float64)
    dist, nb = knn(p, k)
    h = spacing(dist)
    x = torch.as_tensor((p - p.mean(axis=0)) / h, dtype=torch.float32, device=device)
    return x, torch.as_tensor(nb, dtype=torch.long, device=device), h


def knn_density(points: np.ndarray, neighbors: np.ndarray) -> np.ndarray:
    """Return 1 / (mean distance to the K_DENSITY nearest)^2, GeometricProvider's rho before normalising."""
    kd = min(K_DENSITY, neighbors.shape[1])
    d = np.linalg.norm(points[neighbors[:, :kd]] - points[:, None, :], axis=2).mean(1)
    return 1.0 / np.maximum(d, 1e-12) ** 2


@dataclass
class LearnedDirectionProvider:
    """DirectionNet's t_i and rho_i (mean 1), for ``contract(points, cfg, provider)``.

    Parameters
    ----------
    model : DirectionNet
        The network (``load_model``; ``shipped()`` gives the weights in the package).
    device : str, default "cpu"
        "cuda" runs it on the GPU; the result comes back as float64 numpy.
    threads : int or None, default 1
        CPU threads torch uses for the network (restored afterwards); None leaves torch's
        setting. The network is small: on the project's 2 busy cores one thread took 0.5 s
        on the demo scan and two threads 3.7 s (waiting for each other), and ``evaluate
        --workers 2`` runs two processes anyway.
    """

    model: DirectionNet
    device: str = "cpu"
    threads: int | None = 1
    card: dict = field(default_factory=dict)
    name: str = "learned"

    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (rows sampled, t (M, 3), density correction s (M,)) of the network's samples."""
        cfg = self.model.cfg
        rows = subsample(len(points), cfg)
        x, nb, _ = network_input(points[rows], cfg.k, self.device)
        self.model.eval()
        before = torch.get_num_threads()
        try:
            if self.threads:
                torch.set_num_threads(self.threads)
            with torch.no_grad():
                t, s = self.model(x, nb)
        finally:
            torch.set_num_threads(before)
        return rows, t.double().cpu().numpy(), s.double().cpu().numpy()

    def estimate(self, points: np.ndarray, neighbors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        points = np.asarray(points, dtype=np.float64)
        rows, t_s, s_s = self.predict(points)
        nearest = np.arange(len(points)) if len(rows) == len(points) else cKDTree(points[rows]).query(points)[1]
        t = t_s[nearest]
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
        rho = knn_density(points, neighbors) * np.exp(s_s[nearest])
        rho = np.clip(rho / rho.mean(), 0.05, 20.0)  # the geometric provider's bounds
        return t, rho / rho.mean()


def load_model(folder, device: str = "cpu") -> tuple[DirectionNet, dict]:
    """Return (DirectionNet with the weights in ``folder``, its model card)."""
    from safetensors.torch import load_file

    folder = Path(folder)
    for name in (WEIGHTS, CARD):
        if not (folder / name).is_file():
            raise RootscopeError(f"no {name} in the model folder", folder)
    card = json.loads((folder / CARD).read_text())
    net = NetConfig(**card["net"])
    model = DirectionNet(net)
    try:
        model.load_state_dict(load_file(str(folder / WEIGHTS)))
    except RuntimeError as e:
        raise RootscopeError(f"the weights do not fit the network of card.json: {e}", folder / WEIGHTS) from e
    return model.to(device).eval(), card


def save_model(model: DirectionNet, folder, card: dict) -> Path:
    """Write the weights (safetensors) and the model card (JSON, with the network config) to ``folder``."""
    from safetensors.torch import save_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    save_file({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}, str(folder / WEIGHTS))
    (folder / CARD).write_text(json.dumps({**card, "net": asdict(model.cfg)}, indent=2) + "\n")
    return folder


@lru_cache(maxsize=4)
def _cached(folder: str, device: str) -> tuple[DirectionNet, dict]:
    return load_model(folder, device)


def shipped(device: str = "cpu", folder=None) -> LearnedDirectionProvider:
    """Return the provider with the weights shipped in the package (loaded once per process)."""
    model, card = _cached(str(folder or SHIPPED), device)
    return LearnedDirectionProvider(model, device=device, card=card)
