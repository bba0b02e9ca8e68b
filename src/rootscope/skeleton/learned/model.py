"""DirectionNet: a Point-Transformer-style network giving t_i and rho_i (paper Sec. III-A).

Read top to bottom: invariant local geometry -> grouped vector attention over each
point's kNN neighbourhood (Point Transformer v2's form, in pure PyTorch) -> two heads.

- Every input the network sees is rotation and translation invariant: eigenvalues of the
  local covariance, and each neighbour's offset written in the point's own PCA frame as
  absolute coordinates (the frame's axis signs are arbitrary, so only |r . e_a| is used).
  Lengths are in units of h, the cloud's median nearest-neighbour spacing, so the same
  weights hold for mm and cm.
- The direction head is equivariant by construction: it predicts non-negative attention
  weights a_ij, b_ij and forms the neighbourhood tensor
  M_i = C_i / tr C_i + 1/k sum_j (a_ij r^_ij r^_ij^T + b_ij e_j e_j^T)
  (C_i the local covariance, r^ the unit offset, e_j the neighbour's PCA axis); t_i is
  M_i's principal axis by power iteration from the PCA axis. Rotating the cloud rotates
  every term, so t_i rotates with it. t_i is an axis: its sign is arbitrary (W-LBC only
  uses |t_i^T t_j| and the plane normal to t_i).
- The density head scales the kNN density 1 / d_i^2 by exp(s_i), |s_i| <= log_rho_range,
  and the caller normalises rho to mean 1 over the cloud.
- The last layer of both heads starts at zero, so an untrained network gives (nearly)
  the geometric provider's t_i and rho_i; training moves it from there.

Pair computations run in chunks of points (``NetConfig.chunk``), so memory grows with
N x width, not N x k x width; the result does not depend on the chunk size.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import NetConfig

N_POINT_FEATURES = 11
N_PAIR_FEATURES = 6
PAIR_HIDDEN = 32
K_DENSITY = 8  # neighbours of the kNN density, as GeometricProvider


class Geometry:
    """Invariant per-point and per-pair features of a cloud and its kNN graph (no gradient)."""

    def __init__(self, x: torch.Tensor, nbrs: torch.Tensor):
        with torch.no_grad():
            r = x[nbrs] - x[:, None, :]  # (N, k, 3) offsets, in units of h
            q = torch.cat([torch.zeros_like(r[:, :1]), r], dim=1)
            m = q.mean(1)
            qc = q - m[:, None]
            cov = torch.einsum("nka,nkb->nab", qc, qc) / q.shape[1]
            evals, evecs = torch.linalg.eigh(cov)  # ascending
            evals = evals.clamp_min(0.0)
            e = evecs.flip(-1)  # columns e1 (principal), e2, e3
            lam = evals.flip(-1)
            l1 = lam[:, 0].clamp_min(1e-12)
            dist = r.norm(dim=2)
            frame_m = torch.einsum("na,nab->nb", m, e).abs()
            self.point = torch.cat(
                [
                    torch.log(lam + 1e-4),
                    ((lam[:, 0] - lam[:, 1]) / l1)[:, None],
                    ((lam[:, 1] - lam[:, 2]) / l1)[:, None],
                    (lam[:, 2] / l1)[:, None],
                    dist.mean(1, keepdim=True),
                    dist.max(1, keepdim=True).values,
                    frame_m,
                ],
                dim=1,
            )
            self.r = r
            self.rn = dist
            self.e = e
            self.axis = e[:, :, 0]
            self.cov = cov / cov.diagonal(dim1=1, dim2=2).sum(1).clamp_min(1e-12)[:, None, None]
            kd = min(K_DENSITY, nbrs.shape[1])
            self.rho0 = 1.0 / dist[:, :kd].mean(1).clamp_min(1e-6) ** 2
            self.nbrs = nbrs

    def pair(self, rows: torch.Tensor) -> torch.Tensor:
        """Return the (n, k, 6) invariant features of the pairs (i, j) of the given rows."""
        r, e = self.r[rows], self.e[rows]
        proj = torch.einsum("nka,nab->nkb", r, e).abs()
        ax = self.axis[rows]
        axj = self.axis[self.nbrs[rows]]
        nj = self.e[:, :, 2][self.nbrs[rows]]
        return torch.cat(
            [
                proj,
                self.rn[rows][..., None],
                (axj * ax[:, None]).sum(-1).abs()[..., None],
                (nj * e[:, None, :, 2]).sum(-1).abs()[..., None],
            ],
            dim=-1,
        )


class AttentionBlock(nn.Module):
    """Grouped vector attention over each point's k neighbours, then a feed-forward layer.

    Point Transformer v2's grouped vector attention, out_i = sum_j w_ij^g (v_j + p_ij)^g with
    w_ij = softmax_j omega(q_i - k_j + p_ij), where omega's first layer is linear: it is
    applied to q, k and the pair encoding before the neighbour gather (the same maths),
    so the only width-C gather per block is v_j's.
    """

    def __init__(self, width: int, groups: int, ffn: int, pair_hidden: int):
        super().__init__()
        if width % groups:
            raise ValueError(f"width {width} is not a multiple of groups {groups}")
        self.groups = groups
        self.norm1 = nn.LayerNorm(width)
        self.q = nn.Linear(width, groups)  # omega's first layer applied to q_i
        self.k = nn.Linear(width, groups, bias=False)  # ... and to k_j
        self.v = nn.Linear(width, width)
        self.pw = nn.Linear(pair_hidden, groups, bias=False)  # ... and to p_ij
        self.omega = nn.Linear(groups, groups)  # omega's second layer
        self.pv = nn.Parameter(torch.randn(groups, pair_hidden, width // groups) / pair_hidden**0.5)  # p_ij's values
        self.proj = nn.Linear(width, width)
        self.norm2 = nn.LayerNorm(width)
        self.ffn = nn.Sequential(nn.Linear(width, ffn * width), nn.GELU(), nn.Linear(ffn * width, width))

    def forward(self, h: torch.Tensor, nbrs: torch.Tensor, pe_of, chunks) -> torch.Tensor:
        hn = self.norm1(h)
        q, k, v = self.q(hn), self.k(hn), self.v(hn)
        out = []
        for rows in chunks:
            ph = pe_of(rows)  # (n, k, H) hidden pair encoding, shared by the blocks
            nb = nbrs[rows]
            n, kk = nb.shape
            flat = nb.reshape(-1)
            rel = q[rows, None] - k.index_select(0, flat).view(n, kk, -1) + self.pw(ph)
            w = torch.softmax(self.omega(F.relu(rel)), dim=1)  # (n, k, G), over the neighbours
            vj = v.index_select(0, flat).view(n, kk, self.groups, -1)
            agg_v = torch.einsum("nkg,nkgc->ngc", w, vj)
            agg_p = torch.einsum("ngd,gdc->ngc", torch.einsum("nkg,nkd->ngd", w, ph), self.pv)
            out.append((agg_v + agg_p).flatten(1))
        h = h + self.proj(torch.cat(out))
        return h + self.ffn(self.norm2(h))


class DirectionNet(nn.Module):
    """Points and their kNN graph -> (unit axis t_i (N, 3), log density correction s_i (N,)).

    rho_i = rho0_i exp(s_i) with rho0_i the kNN density (``Geometry.rho0``, or the same
    estimate on a denser cloud), normalised to mean 1 by the caller; |s_i| <= log_rho_range.
    """

    def __init__(self, cfg: NetConfig | None = None):
        super().__init__()
        self.cfg = cfg or NetConfig()
        c = self.cfg.width
        self.embed = nn.Sequential(nn.Linear(N_POINT_FEATURES, c), nn.GELU(), nn.Linear(c, c))
        self.pos = nn.Sequential(nn.Linear(N_PAIR_FEATURES, PAIR_HIDDEN), nn.ReLU())
        self.blocks = nn.ModuleList(
            AttentionBlock(c, self.cfg.groups, self.cfg.ffn, PAIR_HIDDEN) for _ in range(self.cfg.blocks)
        )
        self.norm = nn.LayerNorm(c)
        rho_last = nn.Linear(32, 1)
        self.rho_head = nn.Sequential(nn.Linear(c, 32), nn.GELU(), rho_last)
        self.dir_i = nn.Linear(c, 32)
        self.dir_j = nn.Linear(c, 32, bias=False)
        self.dir_pe = nn.Linear(PAIR_HIDDEN, 32, bias=False)
        self.dir_out = nn.Linear(32, 2)
        for last in (rho_last, self.dir_out):
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)
        self.dir_bias = -4.0  # softplus(-4) ~ 0.02: the attention terms start small beside C_i

    def forward(self, x: torch.Tensor, nbrs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (N, 3) positions in units of h, centred; nbrs: (N, k) neighbour indices."""
        geo = Geometry(x, nbrs)
        n = len(x)
        step = max(1, self.cfg.chunk)
        chunks = [torch.arange(s, min(s + step, n), device=x.device) for s in range(0, n, step)]
        cache: dict = {}

        def pe_of(rows):
            if len(chunks) == 1:  # one chunk: encode the pairs once for all blocks
                if "pe" not in cache:
                    cache["pe"] = self.pos(geo.pair(rows))
                return cache["pe"]
            return self.pos(geo.pair(rows))

        h = self.embed(geo.point)
        for blk in self.blocks:
            h = blk(h, nbrs, pe_of, chunks)
        h = self.norm(h)
        s = self.cfg.log_rho_range * torch.tanh(self.rho_head(h)[:, 0])
        ui, uj = self.dir_i(h), self.dir_j(h)
        t = []
        for rows in chunks:
            nb = nbrs[rows]
            z = F.relu(
                ui[rows, None] + uj.index_select(0, nb.reshape(-1)).view(*nb.shape, -1) + self.dir_pe(pe_of(rows))
            )
            ab = F.softplus(self.dir_out(z) + self.dir_bias)  # (n, k, 2) non-negative
            rhat = geo.r[rows] / geo.rn[rows].clamp_min(1e-9)[..., None]
            ej = geo.axis[nb]
            kk = nb.shape[1]
            m = (
                geo.cov[rows]
                + ((ab[..., :1] * rhat).transpose(1, 2) @ rhat + (ab[..., 1:] * ej).transpose(1, 2) @ ej) / kk
            )
            v = geo.axis[rows]
            for _ in range(self.cfg.power_iters):  # principal axis of M_i, from the PCA axis
                v = torch.einsum("nab,nb->na", m, v)
                v = v / v.norm(dim=1, keepdim=True).clamp_min(1e-12)
            t.append(v)
        return torch.cat(t), s


def n_parameters(model: nn.Module) -> int:
    """Return the number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
