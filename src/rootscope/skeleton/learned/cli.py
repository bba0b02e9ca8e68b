"""``rootscope train-directions``: the CLI of the unsupervised training (torch imported on use)."""

from __future__ import annotations

import argparse
import shlex
import sys

from ...argtypes import positive_float, positive_int
from ...errors import RootscopeError
from .config import TrainConfig


def cmd_train_directions(args) -> int:
    try:
        from .train import train_directions
    except ImportError as e:
        raise RootscopeError(f"train-directions needs torch ({e}); install it with pip install 'rootscope[lm]'") from e
    d = TrainConfig()
    cfg = TrainConfig(
        epochs=args.epochs,
        budget_minutes=args.budget_minutes,
        lr=args.lr,
        patch_points=args.patch_points,
        patches_per_scan=args.patches_per_scan,
        batch=args.batch,
        max_scans=args.max_scans,
        unroll=args.unroll,
        beta1=d.beta1,
        beta2=d.beta2,
        smooth=not args.no_smooth,
        conn=not args.no_conn,
        plain_lbc=args.plain_lbc,
        seed=args.seed,
        device=args.device,
    )

    def show(row):
        losses = ", ".join(f"{k[5:]} {v:.4f}" for k, v in row.items() if k.startswith("loss_"))
        part = " (budget reached)" if row.get("partial") else ""
        print(f"epoch {row['epoch']}: {row['steps']} steps, {losses}, {row['seconds']:.0f} s{part}", file=sys.stderr)

    hist = train_directions(
        args.dataset, args.out, cfg, progress=show, command=shlex.join(["rootscope"] + sys.argv[1:])
    )
    print(
        f"{len(hist['epochs'])} epochs, {hist['steps']} steps in {hist['seconds'] / 60:.1f} min "
        f"(stopped by {hist['stopped']}); model in {args.out}"
    )
    return 0


def register(sub) -> None:
    d = TrainConfig()
    p = sub.add_parser(
        "train-directions",
        help="train the learned direction/density network without labels",
        description="Train DirectionNet (the learned t_i / rho_i provider) on the training split's scans of a "
        "`rootscope simulate` data set, unsupervised: L_total = L_W-LBC + beta1 L_smooth + beta2 L_conn "
        "through an unrolled, differentiable W-LBC (no truth is read). Writes config.json, history.json "
        "(losses per epoch, wall time), checkpoint.pt and the model (model.safetensors, card.json) to DIR; "
        "run again with the same DIR to resume.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "dataset", metavar="DATASET", help="folder made by `rootscope simulate` (its manifest's train split)"
    )
    p.add_argument("--out", required=True, metavar="DIR", help="run folder (created; resumed when it has a checkpoint)")
    p.add_argument("--epochs", type=positive_int, default=d.epochs)
    p.add_argument("--budget-minutes", type=positive_float, help="stop after this much wall time (all resumes)")
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--lr", type=positive_float, default=d.lr, help="initial learning rate, halved every 5 epochs")
    p.add_argument("--patch-points", type=positive_int, default=d.patch_points, help="points per training patch")
    p.add_argument("--patches-per-scan", type=positive_int, default=d.patches_per_scan)
    p.add_argument("--batch", type=positive_int, default=d.batch, help="patches per optimiser step")
    p.add_argument("--max-scans", type=positive_int, help="only the first N training scans (default: all)")
    p.add_argument("--unroll", type=positive_int, default=d.unroll, help="contraction iterations unrolled")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--no-smooth", action="store_true", help="ablation: without L_smooth")
    p.add_argument("--no-conn", action="store_true", help="ablation: without L_conn")
    p.add_argument("--plain-lbc", action="store_true", help="ablation: plain LBC's energy instead of L_W-LBC")
    p.set_defaults(func=cmd_train_directions)
