"""Settings of the learned direction/density network and of its unsupervised training.

Plain dataclasses without torch, so a config can be read, recorded and compared where
torch is not installed.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class NetConfig:
    """Shape of ``DirectionNet`` (a Point-Transformer-style network over kNN neighbourhoods).

    Parameters
    ----------
    width : int, default 96
        Feature channels of every attention block.
    blocks : int, default 4
        Grouped vector-attention blocks (Point Transformer v2 style, residual, pre-norm).
    groups : int, default 8
        Attention groups: one softmax weight per group of width / groups channels.
    ffn : int, default 2
        Width multiplier of each block's feed-forward layer.
    power_iters : int, default 8
        Power iterations that turn the learned covariance of a neighbourhood into t_i,
        started from the local-PCA axis.
    log_rho_range : float, default 1.5
        The density head scales the kNN density by exp(+-log_rho_range) at most.
    chunk : int, default 32768
        Points per chunk of the neighbourhood (pair) computations at inference, so a
        large cloud runs in bounded memory; the result does not depend on it.
    sample_fraction : float, default 0.25
        The network runs on this fraction of the contraction's input (a fixed-seed random
        subset, so the choice does not depend on where the cloud is or how it is turned);
        every point takes t and the density correction of its nearest sample. The kNN
        neighbourhoods of the sparser set span twice the radius (more of the tube), and
        the network then costs a quarter.
    k : int, default 12
        Neighbours of each sample in the network's kNN graph.
    """

    width: int = 96
    blocks: int = 4
    groups: int = 8
    ffn: int = 2
    power_iters: int = 8
    log_rho_range: float = 1.5
    chunk: int = 32768
    sample_fraction: float = 0.25
    k: int = 12


@dataclass
class TrainConfig:
    """Settings of ``rootscope train-directions`` (unsupervised, paper eqs. 6, 8-10).

    Parameters
    ----------
    epochs : int, default 50
        Passes over the training scans (the paper: 50); training also stops at the budget.
    budget_minutes : float or None, default None
        Stop (after the current step, with a checkpoint) once this much wall time was spent,
        counted over all resumed runs.
    lr : float, default 1e-3
        Adam's initial learning rate (the paper: 0.001, halved every ``lr_step`` epochs).
    lr_step : int, default 5
    patch_points : int, default 1024
        Points per training patch (the kNN ball around a random seed point).
    patches_per_scan : int, default 2
        Patches drawn from each scan per epoch.
    batch : int, default 4
        Patches per optimiser step (the paper's batch size 4).
    max_scans : int or None, default None
        Use only the first N training scans (a small budget); None: all.
    target_points : int, default 20000
        Each scan is cleaned and downsampled as ``skeletonize`` does before contraction,
        so the network trains on what it sees at inference.
    unroll : int, default 3
        Contraction iterations unrolled in the differentiable W-LBC (dense solves of eq. 6).
    beta1, beta2 : float, default 0.1, 0.1
        Weights of L_smooth (eq. 8) and L_conn (eq. 9) in L_total (eq. 10).
    smooth, conn : bool, default True
        Use L_smooth, L_conn (the ablation turns one off).
    plain_lbc : bool, default False
        Replace L_W-LBC by plain LBC's energy (uniform weights, no tangent projection):
        the ablation "without L_w". That energy does not depend on t or rho, so only
        L_smooth and L_conn train the network.
    rotate : bool, default True
        Random rotation of each patch (the features are rotation invariant already; this
        also covers float error).
    seed : int, default 0
    device : str, default "cpu"
    """

    epochs: int = 50
    budget_minutes: float | None = None
    lr: float = 1e-3
    lr_step: int = 5
    patch_points: int = 1024
    patches_per_scan: int = 2
    batch: int = 4
    max_scans: int | None = None
    target_points: int = 20000
    unroll: int = 3
    beta1: float = 0.1
    beta2: float = 0.1
    smooth: bool = True
    conn: bool = True
    plain_lbc: bool = False
    rotate: bool = True
    seed: int = 0
    device: str = "cpu"
