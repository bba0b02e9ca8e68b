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
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..skeleton.traits import branching_angle
from ..types import RootTree
from .fields import FIELDS

READS_VERSION = 1
#: names of the reads, cited like fields (``[[species_read]]``)
READ_NAMES = (
    "species_read",
    "system_read",
    "condition_read",
    "threshold_read",
    "value_read",
    "compare_read",
    "class_read",
)
SYSTEMS = ("tap", "fibrous")
CONDITIONS = ("control", "drought", "nitrogen_deficit", "phosphorus_deficit", "compaction")
#: fields whose values are positive quantities read on a log scale
_LOG_KINDS = ("count", "length", "density", "volume", "per_length")
#: the tree features (``tree_read_features``) that are lengths, converted with the plant's unit
LENGTH_FEATURES = (
    "radius_q10",
    "radius_q50",
    "radius_q90",
    "primary_radius",
    "mean_length_order_2",
    "mean_length_order_3",
)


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
            out[f"radius_q{int(q * 100)}"] = float(seg_rad[o][min(int(np.searchsorted(cw, q)), len(o) - 1)])
    first = [r for r in roots if r.parent < 0]
    if first:
        main = max(first, key=lambda r: r.length)
        out["primary_radius"] = float(np.median(main.radii))
        out["n_first_order"] = float(len(first))
    by_id = {r.id: r for r in roots}
    angles = [a for r in roots if r.parent in by_id for a in [branching_angle(by_id[r.parent], r)] if a is not None]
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
        with warnings.catch_warnings():  # a feature no plant has: centre 0, scale 1 below
            warnings.simplefilter("ignore", RuntimeWarning)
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
        return {
            "classes": self.classes,
            "coef": self.coef.tolist(),
            "intercept": self.intercept.tolist(),
            "temperature": self.temperature,
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Logistic:
        return cls(
            list(d["classes"]),
            np.asarray(d["coef"], float),
            np.asarray(d["intercept"], float),
            float(d["temperature"]),
            dict(d.get("info", {})),
        )


def fit_logistic(Z: np.ndarray, labels: list, cs=(0.03, 0.1, 0.3, 1.0, 3.0), folds: int = 5, seed: int = 0) -> Logistic:
    """Return a logistic regression whose L2 weight and temperature are chosen by
    cross-validated log-loss on (Z, y); ``info`` records the cross-validated accuracy."""
    # scikit-learn fits; the result is kept as plain arrays (the read needs numpy only)
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import StratifiedKFold

    y = np.asarray(labels)
    classes = sorted(set(y.tolist()))
    if len(classes) < 2:  # one class (a tiny data set): the read is certain, and says so
        return Logistic(
            classes,
            np.zeros((Z.shape[1], len(classes))),
            np.zeros(len(classes)),
            1.0,
            {"cv_accuracy": None, "n": int(len(y)), "note": "a single class"},
        )
    n_min = min(int((y == c).sum()) for c in classes)
    if n_min < 2:  # too few plants of a class to cross-validate: default settings
        m = LogisticRegression(C=1.0, max_iter=4000).fit(Z, y)
        coef, b = m.coef_.T, m.intercept_
        if len(classes) == 2:
            coef, b = np.concatenate([-coef / 2, coef / 2], axis=1), np.array([-b[0] / 2, b[0] / 2])
        return Logistic(classes, coef, b, 1.0, {"C": 1.0, "cv_accuracy": None, "n": int(len(y))})
    k = max(2, min(folds, n_min))
    skf = StratifiedKFold(n_splits=k, shuffle=True, random_state=seed)
    best: tuple[float, float, float, float] | None = None
    for c in cs:
        logits = np.zeros((len(y), len(classes)))
        for tr, te in skf.split(Z, y):
            m = LogisticRegression(C=c, max_iter=2000).fit(Z[tr], y[tr])
            idx = [classes.index(k_) for k_ in m.classes_]
            logits[np.ix_(te, idx)] = (
                m.decision_function(Z[te])
                if len(classes) > 2
                else np.stack([-m.decision_function(Z[te]) / 2, m.decision_function(Z[te]) / 2], 1)
            )
        for t in (0.5, 0.7, 1.0, 1.4, 2.0, 3.0):
            p = _softmax(logits / t)
            ll = -float(np.mean(np.log(np.maximum(p[np.arange(len(y)), [classes.index(v) for v in y]], 1e-12))))
            if best is None or ll < best[0]:
                acc = float(np.mean(np.array(classes)[p.argmax(1)] == y))
                best = (ll, c, t, acc)
    assert best is not None
    _, c, t, acc = best
    m = LogisticRegression(C=c, max_iter=4000).fit(Z, y)
    coef, b = m.coef_.T, m.intercept_
    if len(classes) == 2:  # scikit-learn's binary form: one column for the second class
        coef = np.concatenate([-coef / 2, coef / 2], axis=1)
        b = np.array([-b[0] / 2, b[0] / 2])
    return Logistic(
        classes,
        coef,
        b,
        t,
        {"C": c, "cv_log_loss": round(best[0], 4), "cv_accuracy": round(acc, 4), "n": int(len(y)), "folds": k},
    )


# --------------------------------------------------------------------------- error model


@dataclass
class ErrorModel:
    """The skeleton's relative error per field on the training plants: sorted log(true /
    measured), for all of them and per species (species with ``MIN_SPECIES`` plants).

    ``p_above`` is the share of those errors that put the true value above a threshold,
    ``p_extreme`` the chance that a plant's true value is the largest of several, and
    ``estimate`` the measured value corrected by the median error. Each takes the errors
    of the plant's species when it has them (the species named, or the species read's
    best guess), else of every training plant.
    """

    log_ratios: dict  # field -> sorted np.ndarray (every training plant)
    by_species: dict = field(default_factory=dict)  # species -> field -> sorted np.ndarray
    MIN_SPECIES = 8

    @classmethod
    def fit(cls, pairs: dict, species_pairs: dict | None = None) -> ErrorModel:
        """``pairs``: field -> list of (measured, true) values of training plants;
        ``species_pairs``: species -> the same, per species."""

        def ratios(vals, least):
            r = [math.log(t / m) for m, t in vals if m and t and m > 0 and t > 0]
            return np.sort(np.asarray(r)) if len(r) >= least else None

        out = {name: r for name, vals in pairs.items() if (r := ratios(vals, 10)) is not None}
        per: dict = {}
        for sp, fields in (species_pairs or {}).items():
            got = {name: r for name, vals in fields.items() if (r := ratios(vals, cls.MIN_SPECIES)) is not None}
            if got:
                per[sp] = got
        return cls(out, per)

    def ratios(self, name: str, species: str | None = None) -> np.ndarray | None:
        own = self.by_species.get(species or "", {}).get(name)
        return own if own is not None else self.log_ratios.get(name)

    def p_above(self, name: str, measured: float | None, threshold: float, species: str | None = None) -> float | None:
        r = self.ratios(name, species)
        if r is None or measured is None or not measured > 0 or not threshold > 0:
            return None
        # true = measured * exp(r) > threshold  <=>  r > log(threshold / measured)
        cut = math.log(threshold / measured)
        n = len(r)
        above = n - int(np.searchsorted(r, cut, side="right"))
        return float((above + 0.5) / (n + 1))  # never exactly 0 or 1

    def p_extreme(
        self,
        name: str,
        measured: list,
        largest: bool = True,
        species: list | None = None,
        draws: int = 4000,
        seed: int = 0,
    ) -> list | None:
        """Return, per plant, P(its true value is the largest (smallest)), by sampling each
        plant's error from the training errors of its species."""
        species = species or [None] * len(measured)
        rs = [self.ratios(name, s) for s in species]
        if not measured or any(r is None for r in rs) or any(m is None or not m > 0 for m in measured):
            return None
        rng = np.random.default_rng(seed)
        err = np.column_stack([rng.choice(r, size=draws) for r in rs if r is not None])
        t = np.asarray(measured, float)[None, :] * np.exp(err)
        win = t.argmax(1) if largest else t.argmin(1)
        return [float(x) for x in np.bincount(win, minlength=len(measured)) / draws]

    def estimate(self, name: str, measured: float | None, species: str | None = None) -> float | None:
        """Return the measured value corrected by the median error (None without errors)."""
        r = self.ratios(name, species)
        if r is None or measured is None or not measured > 0:
            return None
        return float(measured * math.exp(float(np.median(r))))

    def to_dict(self) -> dict:
        def enc(d):
            return {k: [round(float(x), 5) for x in v] for k, v in d.items()}

        return {"all": enc(self.log_ratios), "by_species": {s: enc(v) for s, v in self.by_species.items()}}

    @classmethod
    def from_dict(cls, d: dict) -> ErrorModel:
        def dec(x):
            return {k: np.asarray(v, float) for k, v in x.items()}

        return cls(dec(d["all"]), {s: dec(v) for s, v in d.get("by_species", {}).items()})


# --------------------------------------------------------------------------- novelty


@dataclass
class Novelty:
    """P(the plant is of none of the training species) from its distance to the nearest one.

    The distance is the smallest Mahalanobis distance (pooled within-species covariance,
    shrunk) from the plant to a training species' centre. Its calibration holds each
    training species out in turn: the held-out species' plants are novel, the others'
    plants (scored against the model without them) are not; a logistic curve on the log
    distance, with the novel plants weighted to ``prior`` of the whole.
    """

    centres: np.ndarray  # (n_species, d)
    precision: np.ndarray  # (d, d)
    a: float
    b: float

    def distance(self, Z: np.ndarray) -> np.ndarray:
        D = np.atleast_2d(Z)[:, None, :] - self.centres[None, :, :]
        m = np.einsum("nsd,de,nse->ns", D, self.precision, D)
        return np.sqrt(np.maximum(m.min(axis=1), 0.0))

    def p_novel(self, Z: np.ndarray) -> np.ndarray:
        d = np.log(np.maximum(self.distance(Z), 1e-9))
        return 1.0 / (1.0 + np.exp(-(self.a + self.b * d)))

    @staticmethod
    def _geometry(Z: np.ndarray, y: np.ndarray, shrink: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
        classes = sorted(set(y.tolist()))
        centres = np.array([Z[y == c].mean(0) for c in classes])
        R = Z - centres[[classes.index(v) for v in y]]
        cov = R.T @ R / max(len(Z) - len(classes), 1)
        cov = (1 - shrink) * cov + shrink * np.eye(len(cov)) * np.trace(cov) / len(cov)
        return centres, np.linalg.inv(cov)

    @classmethod
    def fit(cls, Z: np.ndarray, labels: list, prior: float = 1 / 6, folds: int = 5, seed: int = 0) -> Novelty:
        """Fit the geometry on every plant; calibrate on held-out species (novel) and
        held-out folds of every species (not novel)."""
        from sklearn.linear_model import LogisticRegression  # fitting only
        from sklearn.model_selection import StratifiedKFold

        y = np.asarray(labels)
        if len(set(y.tolist())) < 3 or min(int((y == c).sum()) for c in set(y.tolist())) < 2:
            # too few species to hold one out: the prior stands for novelty
            centres, prec = cls._geometry(Z, y)
            return cls(centres, prec, float(math.log(prior / (1 - prior))), 0.0)
        xs, ts = [], []
        for held in sorted(set(y.tolist())):
            keep = y != held
            probe = cls(*cls._geometry(Z[keep], y[keep]), a=0.0, b=1.0)
            xs.append(probe.distance(Z[~keep]))
            ts.append(np.ones((~keep).sum()))
        k = max(2, min(folds, min(int((y == c).sum()) for c in set(y.tolist()))))
        for tr, te in StratifiedKFold(k, shuffle=True, random_state=seed).split(Z, y):
            probe = cls(*cls._geometry(Z[tr], y[tr]), a=0.0, b=1.0)
            xs.append(probe.distance(Z[te]))
            ts.append(np.zeros(len(te)))
        x = np.log(np.maximum(np.concatenate(xs), 1e-9))[:, None]
        t = np.concatenate(ts)
        w = np.where(t == 1, prior / max(t.mean(), 1e-9), (1 - prior) / max(1 - t.mean(), 1e-9))
        lr = LogisticRegression(C=10.0).fit(x, t, sample_weight=w)
        centres, prec = cls._geometry(Z, y)
        return cls(centres, prec, float(lr.intercept_[0]), float(lr.coef_[0, 0]))

    def to_dict(self) -> dict:
        return {"centres": self.centres.tolist(), "precision": self.precision.tolist(), "a": self.a, "b": self.b}

    @classmethod
    def from_dict(cls, d: dict) -> Novelty:
        return cls(np.asarray(d["centres"], float), np.asarray(d["precision"], float), float(d["a"]), float(d["b"]))


# --------------------------------------------------------------------------- the read model


@dataclass
class ReadModel:
    """Everything the reads need, fitted on the training split (``fit``), storable as JSON.

    ``species_system`` maps every species the corpus names (training or not) to its
    root-system type (botany, from the species table); ``species_labels`` to its name.
    """

    scaler: Scaler
    species: Logistic
    system: Logistic
    condition: Logistic
    novelty: Novelty
    errors: ErrorModel
    species_medians: dict  # species key -> standardised median features (condition reads)
    species_system: dict
    species_labels: dict
    info: dict = field(default_factory=dict)

    # ---- fitting

    @classmethod
    def fit(cls, plants: list, species_system: dict, species_labels: dict, seed: int = 0) -> ReadModel:
        """``plants``: dicts with ``features`` (``plant_features``), ``species``, ``system``,
        ``condition`` and ``pairs`` ({field: (measured, true)}) of the training plants."""
        names = sorted({k for p in plants for k in p["features"]})
        X = np.array([[p["features"].get(n, np.nan) for n in names] for p in plants], float)
        scaler = Scaler.fit(names, X)
        Z = scaler.transform(X)
        sp = [p["species"] for p in plants]
        medians = {s: np.median(Z[np.asarray(sp) == s], axis=0) for s in sorted(set(sp))}
        species = fit_logistic(Z, sp, seed=seed)
        system = fit_logistic(Z, [p["system"] for p in plants], seed=seed)
        condition = fit_logistic(cls._relative(Z, sp, medians), [p["condition"] for p in plants], seed=seed)
        novelty = Novelty.fit(Z, sp, seed=seed)
        pairs: dict = {}
        species_pairs: dict = {}
        for p in plants:
            for name, mt in p.get("pairs", {}).items():
                pairs.setdefault(name, []).append(mt)
                species_pairs.setdefault(p["species"], {}).setdefault(name, []).append(mt)
        info = {
            "version": READS_VERSION,
            "train_plants": len(plants),
            "features": len(names),
            "species_cv_accuracy": species.info["cv_accuracy"],
            "system_cv_accuracy": system.info["cv_accuracy"],
            "condition_cv_accuracy": condition.info["cv_accuracy"],
        }
        return cls(
            scaler,
            species,
            system,
            condition,
            novelty,
            ErrorModel.fit(pairs, species_pairs),
            {k: v.tolist() for k, v in medians.items()},
            dict(species_system),
            dict(species_labels),
            info,
        )

    @staticmethod
    def _relative(Z: np.ndarray, species: list, medians: dict) -> np.ndarray:
        """[Z - the species' median, Z]: each plant against its species, and as it is."""
        glob = np.median(np.array(list(medians.values())), axis=0) if medians else np.zeros(Z.shape[1])
        M = np.array([np.asarray(medians[s]) if s in medians else glob for s in species])
        return np.hstack([Z - M, Z])

    # ---- reading

    def standardise(self, features: dict) -> np.ndarray:
        x = np.array([[features.get(n, np.nan) for n in self.scaler.names]], float)
        return self.scaler.transform(x)[0]

    def class_probabilities(self, z: np.ndarray, what: str, species: str | None = None) -> dict:
        """Return {class key: probability} of a standardised plant for ``what`` (species,
        system, condition); species adds ``None`` for "none of the training species"."""
        if what == "species":
            p = self.species.proba(z)[0]
            nov = float(self.novelty.p_novel(z)[0])
            out: dict = {c: float(x) * (1 - nov) for c, x in zip(self.species.classes, p, strict=True)}
            out[None] = nov
            return out
        if what == "system":
            # a training species fixes its system type; the novel share goes by the direct read
            sp = self.class_probabilities(z, "species")
            direct = dict(zip(self.system.classes, self.system.proba(z)[0].tolist(), strict=True))
            out = {c: sp[None] * p for c, p in direct.items()}
            for k, p in sp.items():
                if k is not None:
                    s = self.species_system.get(k)
                    out[s] = out.get(s, 0.0) + p
            return out
        if species is None or species not in self.species_medians:
            # the species read's best guess stands in for an unnamed or unseen species
            sp = self.class_probabilities(z, "species")
            species = max((k for k in sp if k is not None), key=lambda k: sp[k])
        rel = self._relative(z[None, :], [species], {k: np.asarray(v) for k, v in self.species_medians.items()})
        return dict(zip(self.condition.classes, self.condition.proba(rel)[0].tolist(), strict=True))

    def species_guess(self, z: np.ndarray, named: str | None = None) -> str | None:
        """Return the species whose errors a plant's reads use: the one named, else the
        species read's likeliest training species unless the plant is more likely novel."""
        if named is not None:
            return named
        sp = self.class_probabilities(z, "species")
        best = max((k for k in sp if k is not None), key=lambda k: sp[k])
        return best if sp[best] > sp[None] else None

    def option_probabilities(self, z: np.ndarray, what: str, keys: list, species: str | None = None) -> list:
        """Return the probability of each option (class keys; None for an unmatched option),
        renormalised over the options: the answer is one of them."""
        probs = self.class_probabilities(z, what, species)
        if what == "species":
            unseen = [k for k in keys if k is not None and k not in self.species.classes]
            sysp = self.class_probabilities(z, "system")
            w = {k: sysp.get(self.species_system.get(k, ""), 0.5) for k in unseen}
            tot = sum(w.values()) or 1.0
            raw = [
                probs.get(k, 0.0) if k in self.species.classes else (probs[None] * w[k] / tot if k in w else 0.0)
                for k in keys
            ]
        else:
            raw = [probs.get(k, 0.0) if k is not None else 0.0 for k in keys]
        s = sum(raw)
        return [r / s for r in raw] if s > 0 else [1.0 / len(keys)] * len(keys)

    # ---- storage

    def to_dict(self) -> dict:
        return {
            "version": READS_VERSION,
            "scaler": self.scaler.to_dict(),
            "species": self.species.to_dict(),
            "system": self.system.to_dict(),
            "condition": self.condition.to_dict(),
            "novelty": self.novelty.to_dict(),
            "errors": self.errors.to_dict(),
            "species_medians": self.species_medians,
            "species_system": self.species_system,
            "species_labels": self.species_labels,
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: dict) -> ReadModel:
        return cls(
            Scaler.from_dict(d["scaler"]),
            Logistic.from_dict(d["species"]),
            Logistic.from_dict(d["system"]),
            Logistic.from_dict(d["condition"]),
            Novelty.from_dict(d["novelty"]),
            ErrorModel.from_dict(d["errors"]),
            dict(d["species_medians"]),
            dict(d["species_system"]),
            dict(d["species_labels"]),
            dict(d.get("info", {})),
        )


# --------------------------------------------------------------------------- reads of an item

#: short names of the classes in a read
SYSTEM_NAMES = {"tap": "tap", "fibrous": "fibrous", "heart": "heart", "plate": "plate", "adventitious": "adventitious"}
CONDITION_NAMES = {
    "control": "control",
    "drought": "drought",
    "nitrogen_deficit": "nitrogen deficiency",
    "phosphorus_deficit": "phosphorus deficiency",
    "compaction": "soil compaction",
}
_WHAT_READ = {"species": "species_read", "system": "system_read", "condition": "condition_read"}


def _name(model: ReadModel, what: str, key, option_text: str | None = None) -> str:
    if key is None:
        return option_text or "none of the training species"
    if what == "species":
        return model.species_labels.get(key, str(key).replace("_", " "))
    return (SYSTEM_NAMES if what == "system" else CONDITION_NAMES).get(key, str(key))


def _ranked(entries: list, top: int | None = None) -> list:
    out = sorted(entries, key=lambda e: -e["p"])
    return out[:top] if top else out


def _boolean_ranked(holds: float) -> list:
    """The entries of a True/False read that holds with probability ``holds``, likeliest first."""
    return _ranked(
        [
            {"letter": None, "key": True, "label": "True", "p": holds},
            {"letter": None, "key": False, "label": "False", "p": 1.0 - holds},
        ]
    )


def item_reads(item: dict, model: ReadModel, letters: str = "ABCDE") -> dict:
    """Return the reads of an item (see the module docstring).

    - one plant: the class reads (ranked over the item's options, with their letters,
      when the options are of that class; else the likeliest classes);
    - a threshold (``item["threshold"]``: field, op, value): the threshold read;
    - a value question (``item["value_of"]``: (field, plant index or None)): the value
      read, the measured value corrected by the skeleton's median error;
    - several plants compared (``item["compare"]``: (field, "max" | "min")): the compare read;
    - several plants and a class asked of one of them (``item["compare_class"]``: (what,
      class key), "Which plant was drought-stressed?"): the compare read is each plant's
      probability of that class (its class read's), likeliest first; they need not sum to
      one (two plants can both be tap-rooted, and the read then says so);
    - a yes/no question whether several plants are of a class (``item["class_test"]``:
      (what, class key, "all" | "any", plant numbers), "Are both plants tap-rooted?"): the
      class read, the probability that it holds, from each plant's class read taken as
      independent.

    Errors are those of each plant's species: the one the prompt names (``species`` with
    ``species_label``), else the species read's best guess, else every training plant's.
    The item needs ``plants`` with ``read_features`` (None: no class reads for that plant).
    """
    reads: dict = {}
    plants = item["plants"]
    what_opts, keys = item.get("option_classes") or (None, None)
    zs = [model.standardise(p["read_features"]) if p.get("read_features") is not None else None for p in plants]
    named = [p.get("species") if p.get("species_label") else None for p in plants]
    guess = [model.species_guess(z, n) if z is not None else n for z, n in zip(zs, named, strict=True)]
    if len(plants) == 1 and zs[0] is not None:
        z = zs[0]
        for what in ("species", "system", "condition"):
            if what_opts == what and keys:
                option_p = model.option_probabilities(z, what, list(keys), named[0])
                opts = item.get("options") or [None] * len(keys)
                entries = [
                    {"letter": letters[i], "key": k, "label": _name(model, what, k, opts[i]), "p": pr}
                    for i, (k, pr) in enumerate(zip(keys, option_p, strict=True))
                ]
                reads[_WHAT_READ[what]] = {"what": what, "ranked": _ranked(entries)}
                continue
            probs = model.class_probabilities(z, what, named[0])
            entries = [{"letter": None, "key": k, "label": _name(model, what, k), "p": pr} for k, pr in probs.items()]
            reads[_WHAT_READ[what]] = {"what": what, "ranked": _ranked(entries, 3)}

    def value(k, name):
        e = plants[k]["fields"].get(name) or {}
        return e.get("value")

    thr = item.get("threshold")
    if thr:
        k = (thr.get("plant") or 1) - 1
        pa = model.errors.p_above(thr["field"], value(k, thr["field"]), float(thr["value"]), guess[k])
        if pa is not None:
            holds = pa if thr["op"] == ">" else 1.0 - pa
            reads["threshold_read"] = {"what": "boolean", "ranked": _boolean_ranked(holds)}
    if item.get("value_of"):
        name, plant = item["value_of"]
        k = (plant or 1) - 1
        est = model.errors.estimate(name, value(k, name), guess[k])
        if est is not None:
            reads["value_read"] = {
                "what": "value",
                "field": name,
                "plant": plant,
                "value": est,
                "measured": value(k, name),
                "species": guess[k],
                "ranked": [],
            }

    def class_p(k: int, what: str, key) -> float:  # plant k's probability of a class (k from 1)
        z = zs[k - 1]
        return 0.0 if z is None else model.class_probabilities(z, what, named[k - 1]).get(key, 0.0)

    every_plant_read = len(plants) > 1 and all(z is not None for z in zs)
    cls_ = item.get("compare_class")
    if cls_ and every_plant_read:
        what, key = cls_
        p = [class_p(k, what, key) for k in range(1, len(plants) + 1)]
        reads["compare_read"] = {
            "what": "plant",
            "class": [what, key],
            "ranked": _ranked(
                [{"letter": None, "key": i + 1, "label": f"plant {i + 1}", "p": x} for i, x in enumerate(p)]
            ),
        }
    test = item.get("class_test")
    if test and every_plant_read:
        what, key, how, which = test
        p = [class_p(k, what, key) for k in which]
        holds = math.prod(p) if how == "all" else 1.0 - math.prod(1.0 - x for x in p)
        reads["class_read"] = {
            "what": "boolean",
            "class": [what, key],
            "plants": list(which),
            "how": how,
            "ranked": _boolean_ranked(holds),
        }
    cmp_ = item.get("compare")
    if cmp_ and len(plants) > 1:
        name, direction = cmp_
        pe = model.errors.p_extreme(name, [value(k, name) for k in range(len(plants))], direction == "max", guess)
        if pe is not None:
            reads["compare_read"] = {
                "what": "plant",
                "field": name,
                "direction": direction,
                "ranked": _ranked(
                    [{"letter": None, "key": i + 1, "label": f"plant {i + 1}", "p": pr} for i, pr in enumerate(pe)]
                ),
            }
    return reads


def entry_text(e: dict) -> str:
    return (f"({e['letter']}) " if e.get("letter") else "") + f"{e['label']} {e['p']:.2f}"


def read_text(read: dict, fmt: Callable | None = None) -> str:
    """Return a read as the prompt shows it: ``(B) Lupinus albus 0.81, then (D) ... 0.12``;
    a value read as ``<estimate> (measured <value>, corrected for the skeleton's error on
    <species>)``, its numbers written by ``fmt(field, value)``."""
    if read["what"] == "value":
        f = fmt or (lambda name, v: f"{v:.3g}")
        whose = model_species_words(read.get("species"))
        return (
            f"{f(read['field'], read['value'])} (measured {f(read['field'], read['measured'])}, "
            f"corrected for the skeleton's typical error on {whose})"
        )
    return ", then ".join(entry_text(e) for e in read["ranked"])


def model_species_words(species: str | None) -> str:
    return "training plants of this species" if species else "all training plants"


def reads_block(reads: dict, fmt: Callable | None = None) -> str:
    """Return the ``[Reads]`` lines of a prompt, one ``name: read`` per read."""
    return "\n".join(f"{name}: {read_text(reads[name], fmt)}" for name in READ_NAMES if name in reads)


def top(read: dict):
    """Return the key of a read's likeliest entry (its letter when the options have letters)."""
    e = read["ranked"][0]
    return e["letter"] or e["key"]
