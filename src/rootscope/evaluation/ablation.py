"""Loss ablation (paper Table IV): the learned provider trained with each loss term removed.

Each variant is a ``rootscope train-directions`` run with the same settings and budget,
except the one term; each is then scored like ``evaluate skeleton``'s ``wlbc-learned`` (W-LBC
with that network's t_i and rho_i) on one split. A variant whose run folder already holds a
finished run is not trained again (an interrupted one resumes).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

from ..skeleton import SkeletonConfig
from ..skeleton.learned.config import TrainConfig
from .skeleton import _f, evaluate_skeleton

# run folder -> (row label, TrainConfig fields that differ from the full model)
VARIANTS: dict[str, tuple[str, dict]] = {
    "plain-lbc": ("without L_W-LBC (plain LBC)", {"plain_lbc": True}),
    "no-smooth": ("without L_smooth", {"smooth": False}),
    "no-conn": ("without L_conn", {"conn": False}),
    "full": ("full model", {}),
}


def evaluate_ablation(
    dataset,
    runs,
    split: str = "test",
    train: TrainConfig | None = None,
    workers: int = 1,
    limit: int | None = None,
    progress: Callable | None = None,
    train_progress: Callable | None = None,
) -> dict:
    """Return the Table IV report: per variant, the skeleton scores and its training summary."""
    from ..skeleton.learned.train import train_directions  # torch: imported on use

    base = train or TrainConfig()
    runs = Path(runs)
    report: dict = {"dataset": str(dataset), "split": split, "runs": str(runs), "variants": {}}
    for key, (label, change) in VARIANTS.items():
        folder = runs / key
        cfg = dataclasses.replace(base, **change)
        hist = train_directions(dataset, folder, cfg, progress=train_progress)
        ev = evaluate_skeleton(
            dataset,
            split=split,
            methods=("wlbc",),
            workers=workers,
            limit=limit,
            progress=progress,
            config=SkeletonConfig(provider=f"learned:{folder}"),
        )
        report["n_scans"] = ev["n_scans"]
        report["variants"][key] = {
            "label": label,
            "train": dataclasses.asdict(cfg),
            "epochs": len(hist["epochs"]),
            "steps": hist["steps"],
            "train_seconds": hist["seconds"],
            "last_epoch": hist["epochs"][-1] if hist["epochs"] else None,
            "scores": ev["methods"]["wlbc"],
            "per_scan": ev["per_scan"],
        }
        (runs / "ablation_partial.json").write_text(json.dumps(report, indent=2, default=float) + "\n")
    return report


def ablation_markdown(report: dict, command: str = "") -> str:
    """Return Table IV's layout (RCA/LRA by bucket) plus TLA and each variant's training."""
    lines = [f"Command: `{command}`  "] if command else []
    lines.append(f"Data: `{report['dataset']}`, split `{report['split']}`, {report.get('n_scans', '?')} scans\n")
    lines.append("| Model | RCA (<100) | LRA (<100) | RCA (100-500) | LRA (100-500) | TLA (all) | steps | minutes |")
    lines.append("|---|---:|---:|---:|---:|---:|---:|---:|")
    for v in report["variants"].values():
        m = v["scores"]
        lines.append(
            f"| {v['label']} | {_f(m['rca']['lt100'])} | {_f(m['lra']['lt100'])} | {_f(m['rca']['100to500'])} | "
            f"{_f(m['lra']['100to500'])} | {_f(m['tla']['all'])} | {v['steps']} | {v['train_seconds'] / 60:.1f} |"
        )
    return "\n".join(lines) + "\n"
