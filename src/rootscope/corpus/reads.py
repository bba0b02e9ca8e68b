"""Calibrated reads: what the training split says about a plant, as evidence the model cites.

A 135 M-parameter language model is a poor classifier of 25 numbers read as digits; a
calibrated classifier is a good one. So the evidence carries *reads*, computed by
rootscope and cited by the model like any other field:

- ``species_read``, ``system_read``, ``condition_read``: the option probabilities of
  classifiers fitted on the *extracted* traits of the training split (what inference
  sees, never the simulator's truth), ranked, most likely first, each option's letter
  beside its name: ``(B) Lupinus albus 0.81, then (D) Pisum sativum 0.12, then ...``.
  (Measured with SmolLM2-135M-Instruct: with the probabilities in option order the model
  stayed at chance after 120 steps; ranked with the letters, it learned to cite the read
  in 30.)
- ``threshold_read``: the probability that the *true* value lies on each side of a
  question's threshold, given the measured one and the skeleton's relative error on the
  training plants (``ErrorModel``).
- ``compare_read``: the probability that each plant of a comparison has the largest (or
  smallest) true value, from the same error model.

Classifiers
-----------
Multinomial logistic regression on standardised features (``plant_features``: the
evidence fields on a log scale where they are positive quantities, plus the radius,
branching-angle and depth-profile distributions of the extracted tree), its L2 weight
and a temperature chosen by cross-validation on the training plants. It is stored as
plain numbers (JSON), so the shipped analyst needs no pickled scikit-learn object.

The condition classifier reads each plant against its own species (the features minus
the species' training median), since a condition shifts a species away from its own
norm; for a species without training plants the global median stands in.

Species without training plants (the corpus's zero-shot species) cannot be classes. A
novelty probability, P(none of the training species), comes from the distance of the
plant to the nearest training species (Mahalanobis, in the classifier's standardised
space), calibrated by holding each training species out in turn (``Novelty``); an
option outside the training species gets that probability, shared in proportion to its
root-system type's read (the species' system type is botanical knowledge, from the
species table, not from any plant of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..skeleton.traits import branching_angle
from ..types import RootTree
from .fields import FIELDS

READS_VERSION = 1
#: names of the reads, cited like fields (``[[species_read]]``)
READ_NAMES = ("species_read", "system_read", "condition_read", "threshold_read", "compare_read")
SYSTEMS = ("tap", "fibrous")
CONDITIONS = ("control", "drought", "nitrogen_deficit", "phosphorus_deficit", "compaction")
#: fields whose values are positive quantities read on a log scale
_LOG_KINDS = ("count", "length", "density", "volume", "per_length")


# --------------------------------------------------------------------------- features


def tree_read_features(tree: RootTree) -> dict:
    """Return distribution features of a root tree that the evidence fields summarise away:
    radius quantiles (length-weighted), the primary's radius, branching-angle quantiles,
    the share of length in five depth bands, and the mean lateral length per order."""
    roots = [r for r in tree.roots if len(r.points) >= 2]
    out: dict = {}
    if not roots:
        return out
    seg_len = np.concatenate([np.linalg.norm(np.diff(r.points, axis=0), axis=1) for r in roots])
    seg_rad = np.concatenate([0.5 * (r.radii[:-1] + r.radii[1:]) for r in roots])
    if seg_len.sum() > 0:
        o = np.argsort(seg_rad)
        cw = np.cumsum(seg_len[o]) / seg_len.sum()
        for q in (0.1, 0.5, 0.9):
            out[f"radius_q{int(q * 100)}"] = float(seg_rad[o][min(np.searchsorted(cw, q), len(o) - 1)])
    first = [r for r in roots if r.parent < 0]
    if first:
        main = max(first, key=lambda r: r.length)
        out["primary_radius"] = float(np.median(main.radii))
        out["n_first_order"] = float(len(first))
    by_id = {r.id: r for r in roots}
    angles = [a for r in roots if r.parent in by_id
              for a in [branching_angle(by_id[r.parent], r)] if a is not None]
    if angles:
        for q in (0.25, 0.5, 0.75):
            out[f"angle_q{int(q * 100)}"] = float(np.quantile(angles, q))
    pts = np.vstack([r.points for r in roots])
    h = pts @ tree.up
    top, span = float(h.max()), float(h.max() - h.min())
    if span > 0:
        mids = np.concatenate([0.5 * (r.points[:-1] + r.points[1:]) for r in roots]) @ tree.up
        band = np.clip(((top - mids) / span * 5).astype(int), 0, 4)
        share = np.bincount(band, weights=seg_len, minlength=5) / max(seg_len.sum(), 1e-12)
        for k in range(5):
            out[f"depth_share_{k + 1}"] = float(share[k])
    for order in (2, 3):
        ls = [r.length for r in roots if r.order == order]
        out[f"mean_length_order_{order}"] = float(np.mean(ls)) if ls else 0.0
    return out


def plant_features(values: dict, extra: dict | None = None) -> dict:
    """Return the classifier features of a plant: every evidence field (positive quantities
    as log(1 + x)) and the tree's distribution features; missing ones are NaN."""
    out = {}
    for f in FIELDS:
        v = values.get(f.name)
        v = float("nan") if v is None else float(v)
        out[f.name] = math.log1p(max(v, 0.0)) if f.kind in _LOG_KINDS and math.isfinite(v) else v
    for k, v in (extra or {}).items():
        v = float(v)
        out[k] = math.log1p(max(v, 0.0)) if k.startswith(("radius", "primary", "mean_length", "n_first")) else v
    return out


# --------------------------------------------------------------------------- models


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


@dataclass
class Scaler:
    """Median and spread per feature; missing values become 0 (the median) after scaling."""

    names: list
    centre: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, names: list, X: np.ndarray) -> Scaler:
        centre = np.nanmedian(X, axis=0)
        q75, q25 = np.nanpercentile(X, 75, axis=0), np.nanpercentile(X, 25, axis=0)
        scale = np.where((q75 - q25) > 1e-9, (q75 - q25) / 1.349, np.nanstd(X, axis=0))
        scale = np.where(np.isfinite(scale) & (scale > 1e-9), scale, 1.0)
        return cls(list(names), np.where(np.isfinite(centre), centre, 0.0), scale)

    def transform(self, X: np.ndarray) -> np.ndarray:
        Z = (X - self.centre) / self.scale
        return np.clip(np.nan_to_num(Z, nan=0.0), -8.0, 8.0)

    def to_dict(self) -> dict:
        return {"names": self.names, "centre": self.centre.tolist(), "scale": self.scale.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Scaler:
        return cls(list(d["names"]), np.asarray(d["centre"], float), np.asarray(d["scale"], float))


@dataclass
class Logistic:
    """A fitted multinomial logistic regression with a temperature: p = softmax((X W + b) / T)."""

    classes: list
    coef: np.ndarray  # (n_features, n_classes)
    intercept: np.ndarray  # (n_classes,)
    temperature: float = 1.0
    info: dict = field(default_factory=dict)

    def proba(self, Z: np.ndarray) -> np.ndarray:
        return _softmax((np.atleast_2d(Z) @ self.coef + self.intercept) / self.temperature)

    def to_dict(self) -> dict:
        return {"classes": self.classes, "coef": self.coef.tolist(), "intercept": self.intercept.tolist(),
                "temperature": self.temperature, "info": self.info}

    @classmethod
    def from_dict(cls, d: dict) -> Logistic:
        return cls(list(d["classes"]), np.asarray(d["coef"], float), np.asarray(d["intercept"], float),
                   float(d["temperature"]), dict(d.get("info", {})))


def fit_logistic(Z: np.ndarray, y: list, cs=(0.03, 0.1, 0.3, 1.0, 3.0), folds: int = 5, seed: int = 0) -> Logistic:
    """Return a logistic regression whose L2 weight and temperature are chosen by
    cross-validated log-loss on (Z, y); ``info`` records the cross-validated accuracy."""
    # scikit-learn fits; the result is kept as plain arrays (the read needs numpy only)
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import StratifiedKFold

    y = np.asarray(y)
    classes = sorted(set(y.tolist()))
    n_min = min(int((y == c).sum()) for c in classes)
    k = max(2, min(folds, n_min))
    skf = StratifiedKFold(n_splits=k, shuffle=True, random_state=seed)
    best = None
    for c in cs:
        logits = np.zeros((len(y), len(classes)))
        for tr, te in skf.split(Z, y):
            m = LogisticRegression(C=c, max_iter=2000).fit(Z[tr], y[tr])
            idx = [classes.index(k_) for k_ in m.classes_]
            logits[np.ix_(te, idx)] = m.decision_function(Z[te]) if len(classes) > 2 else np.stack(
                [-m.decision_function(Z[te]) / 2, m.decision_function(Z[te]) / 2], 1)
        for t in (0.5, 0.7, 1.0, 1.4, 2.0, 3.0):
            p = _softmax(logits / t)
            ll = -float(np.mean(np.log(np.maximum(p[np.arange(len(y)), [classes.index(v) for v in y]], 1e-12))))
            if best is None or ll < best[0]:
                acc = float(np.mean(np.array(classes)[p.argmax(1)] == y))
                best = (ll, c, t, acc)
    _, c, t, acc = best
    m = LogisticRegression(C=c, max_iter=4000).fit(Z, y)
    coef, b = m.coef_.T, m.intercept_
    if len(classes) == 2:  # scikit-learn's binary form: one column for the second class
        coef = np.concatenate([-coef / 2, coef / 2], axis=1)
        b = np.array([-b[0] / 2, b[0] / 2])
    return Logistic(classes, coef, b, t, {"C": c, "cv_log_loss": round(best[0], 4), "cv_accuracy": round(acc, 4),
                                          "n": int(len(y)), "folds": k})


# --------------------------------------------------------------------------- error model


@dataclass
class ErrorModel:
    """The skeleton's relative error per field on the training plants: sorted log(true /
    measured). ``p_above(field, measured, threshold)`` is the share of those errors that put
    the true value above the threshold."""

    log_ratios: dict  # field -> sorted np.ndarray

    @classmethod
    def fit(cls, pairs: dict) -> ErrorModel:
        """``pairs``: field -> list of (measured, true) values of training plants."""
        out = {}
        for name, vals in pairs.items():
            r = [math.log(t / m) for m, t in vals if m and t and m > 0 and t > 0]
            if len(r) >= 10:
                out[name] = np.sort(np.asarray(r))
        return cls(out)

    def p_above(self, name: str, measured: float | None, threshold: float) -> float | None:
        r = self.log_ratios.get(name)
        if r is None or measured is None or not measured > 0 or not threshold > 0:
            return None
        # true = measured * exp(r) > threshold  <=>  r > log(threshold / measured)
        cut = math.log(threshold / measured)
        n = len(r)
        above = n - np.searchsorted(r, cut, side="right")
        return float((above + 0.5) / (n + 1))  # never exactly 0 or 1

    def p_extreme(self, name: str, measured: list, largest: bool = True, draws: int = 4000,
                  seed: int = 0) -> list | None:
        """Return, per plant, P(its true value is the largest (smallest)), by sampling each
        plant's error from the training errors."""
        r = self.log_ratios.get(name)
        if r is None or not measured or any(m is None or not m > 0 for m in measured):
            return None
        rng = np.random.default_rng(seed)
        t = np.asarray(measured, float)[None, :] * np.exp(rng.choice(r, size=(draws, len(measured))))
        win = t.argmax(1) if largest else t.argmin(1)
        return [float(x) for x in np.bincount(win, minlength=len(measured)) / draws]

    def to_dict(self) -> dict:
        return {k: [round(float(x), 5) for x in v] for k, v in self.log_ratios.items()}

    @classmethod
    def from_dict(cls, d: dict) -> ErrorModel:
        return cls({k: np.asarray(v, float) for k, v in d.items()})
