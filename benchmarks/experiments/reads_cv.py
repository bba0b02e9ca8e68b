"""Experiment (issue 15): which classifier makes the calibrated reads.

Five-fold cross-validation on the benchmark's *training* plants (their extracted traits,
the corpus's cache ``extracted.json`` + ``extracted_tree.npz``), for the species (the
training species only), the root-system type and the growth condition: accuracy and
log-loss of the logistic regression the reads use (``corpus.reads.fit_logistic``) against
a random forest, gradient boosting, and "boosted": small trees (``BOOSTING``) with a
temperature chosen by cross-validated log-loss, with the 25 evidence fields alone and with
the tree's distribution features too. Then, held out: the reads fitted as the corpus fits
them (``ReadModel.fit`` on every training plant), as shipped and with their system and
condition classifiers replaced by the boosted ones, and their accuracy on the val and test
plants (the condition read given the plant's species where it is a training species, as a
question names it, else the species read's guess; the system read with the species
unnamed). The held-out rows are what decides: on 2026-12-17 boosting read the condition at
0.900 against 0.854 in the five folds, but 0.833 against 0.833 on val and 0.817 against
0.833 on test, so the reads stayed logistic.

With ``--unseen``, also two condition models for plants of a species without training
plants, scored on the val and test plants of such species: each training plant read
against its nearest *other* training species (as an unseen species is read) and the plain
features without any species reference.

Usage: python benchmarks/experiments/reads_cv.py [DATASET] [--unseen]   (default data/benchmark)
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
from sklearn.model_selection import StratifiedKFold, cross_val_predict

from rootscope.corpus.evidence import extracted_values
from rootscope.corpus.extract import read_tree
from rootscope.corpus.reads import ReadModel, Scaler, _softmax, fit_logistic, plant_features, tree_read_features
from rootscope.dataset import read_manifest

ZERO_SHOT = ("crypsis_aculeata", "medicago_truncatula")
BOOSTING = {"learning_rate": 0.2, "max_iter": 60, "max_leaf_nodes": 5}


class Boosted:
    """Boosted trees with a temperature, read like ``corpus.reads.Logistic`` (``classes``,
    ``proba``, ``info``)."""

    def __init__(self, model, temperature, info):
        self.model, self.temperature, self.info = model, temperature, info
        self.classes = [str(c) for c in model.classes_]

    def proba(self, Z):
        return _softmax(np.log(np.maximum(self.model.predict_proba(np.atleast_2d(Z)), 1e-300)) / self.temperature)


def fit_boosted(Z, labels, seed=0):
    y = np.asarray(labels)
    classes = sorted(set(y.tolist()))
    truth = np.array([classes.index(v) for v in y])
    logp = np.log(
        np.maximum(
            cross_val_predict(
                HistGradientBoostingClassifier(random_state=seed, early_stopping=False, **BOOSTING),
                Z,
                y,
                cv=StratifiedKFold(5, shuffle=True, random_state=seed),
                method="predict_proba",
            ),
            1e-300,
        )
    )
    best = None
    for t in (0.5, 0.7, 1.0, 1.4, 2.0, 3.0, 4.0):
        p = _softmax(logp / t)
        ll = -float(np.mean(np.log(np.maximum(p[np.arange(len(y)), truth], 1e-12))))
        if best is None or ll < best[0]:
            best = (ll, t, float(np.mean(p.argmax(1) == truth)))
    model = HistGradientBoostingClassifier(random_state=seed, early_stopping=False, **BOOSTING).fit(Z, y)
    return Boosted(model, best[1], {"cv_accuracy": round(best[2], 4), "cv_log_loss": round(best[0], 4)})


UNSEEN = "--unseen" in sys.argv
args = [a for a in sys.argv[1:] if a != "--unseen"]
ds = Path(args[0] if args else "data/benchmark")
rows = [r for r in read_manifest(ds) if r["split"] == "train" and r["species"] not in ZERO_SHOT]
feats, base, ys = [], [], {"species": [], "system": [], "condition": []}
for r in rows:
    rec = json.loads((ds / r["plant_id"] / "extracted.json").read_text())
    if "error" in rec:
        continue
    vals = extracted_values(rec)
    extra = tree_read_features(read_tree(ds / r["plant_id"] / "extracted_tree.npz"))
    feats.append(plant_features(vals, extra))
    base.append(plant_features(vals))
    ys["species"].append(r["species"])
    ys["system"].append(r["system"])
    ys["condition"].append(r["condition"])
names = sorted(feats[0])
bnames = sorted(base[0])
X = np.array([[f.get(n, np.nan) for n in names] for f in feats])
XB = np.array([[f.get(n, np.nan) for n in bnames] for f in base])
print(f"{len(X)} training plants, {len(names)} features ({len(bnames)} evidence fields)")


def species_relative(Z, species):
    sp = np.asarray(species)
    out = Z.copy()
    for s in set(species):
        m = sp == s
        out[m] -= np.median(Z[m], axis=0)
    return out


for task in ("species", "system", "condition"):
    y = np.asarray(ys[task])
    for label, M, nm in (("fields", XB, bnames), ("fields+tree", X, names)):
        Z = Scaler.fit(nm, M).transform(M)
        if task == "condition":
            Z = np.hstack([species_relative(Z, ys["species"]), Z])
        skf = StratifiedKFold(5, shuffle=True, random_state=0)
        res = {}
        lr = fit_logistic(Z, list(y))
        res["logistic"] = (lr.info["cv_accuracy"], lr.info["cv_log_loss"])
        bt = fit_boosted(Z, list(y))
        res["boosted"] = (bt.info["cv_accuracy"], bt.info["cv_log_loss"])
        for mname, m in (
            ("forest", RandomForestClassifier(500, random_state=0, n_jobs=2)),
            ("boosting", HistGradientBoostingClassifier(random_state=0)),
        ):
            p = cross_val_predict(m, Z, y, cv=skf, method="predict_proba")
            cls = sorted(set(y))
            acc = float(np.mean(np.array(cls)[p.argmax(1)] == y))
            ll = -float(np.mean(np.log(np.maximum(p[np.arange(len(y)), [cls.index(v) for v in y]], 1e-12))))
            res[mname] = (round(acc, 4), round(ll, 4))
        print(task, label, json.dumps(res))


def plant_rows(split):
    out = []
    for r in read_manifest(ds):
        if r["split"] != split:
            continue
        rec = json.loads((ds / r["plant_id"] / "extracted.json").read_text())
        if "error" in rec:
            continue
        extra = tree_read_features(read_tree(ds / r["plant_id"] / "extracted_tree.npz"))
        out.append({**r, "features": plant_features(extracted_values(rec), extra)})
    return out


train = [p for p in plant_rows("train") if p["species"] not in ZERO_SHOT]
systems = {r["species"]: r["system"] for r in read_manifest(ds)}
labels = {s: s for s in systems}
shipped = ReadModel.fit(train, systems, labels)
Zt = shipped.scaler.transform(np.array([[p["features"].get(n, np.nan) for n in shipped.scaler.names] for p in train]))
medians = {k: np.asarray(v) for k, v in shipped.species_medians.items()}
rel = ReadModel._relative(Zt, [p["species"] for p in train], medians)
fits = {
    "logistic (shipped)": shipped,
    "boosted system and condition": dataclasses.replace(
        shipped,
        system=fit_boosted(Zt, [p["system"] for p in train]),
        condition=fit_boosted(rel, [p["condition"] for p in train]),
    ),
}
for split in ("val", "test"):
    rows = plant_rows(split)
    for name, model in fits.items():
        hit = {"condition": [], "system": []}
        for p in rows:
            z = model.standardise(p["features"])
            named = p["species"] if p["species"] in model.species_medians else None
            c = model.class_probabilities(z, "condition", named)
            hit["condition"].append(max(c, key=c.get) == p["condition"])
            s_ = model.class_probabilities(z, "system")
            hit["system"].append(max(s_, key=s_.get) == p["system"])
        print(
            f"held out, {split} ({len(rows)} plants), {name}: condition {np.mean(hit['condition']):.3f}, "
            f"system {np.mean(hit['system']):.3f}"
        )

        grp = np.array([p["species"] in model.species_medians for p in rows])
        hc = np.array(hit["condition"])
        print(
            f"    condition on training species {hc[grp].mean():.3f} ({grp.sum()} plants), others "
            f"{hc[~grp].mean() if (~grp).any() else float('nan'):.3f} ({(~grp).sum()})"
        )

if UNSEEN:
    names_m = sorted(medians)
    Mm = np.array([medians[k] for k in names_m])

    def nearest(z, other_than=None):
        for k in np.argsort(((Mm - z) ** 2).sum(1)):
            if names_m[k] != other_than:
                return Mm[k]

    cond_tr = [p["condition"] for p in train]
    rel_other = np.array([z - nearest(z, p["species"]) for z, p in zip(Zt, train, strict=True)])
    unseen = {
        "nearest other species": fit_logistic(np.hstack([rel_other, Zt]), cond_tr),
        "plain": fit_logistic(Zt, cond_tr),
    }
    for split in ("val", "test"):
        rows = [p for p in plant_rows(split) if p["species"] not in shipped.species_medians]
        for name, m in unseen.items():
            hits = []
            for p in rows:
                z = shipped.standardise(p["features"])
                x = np.hstack([z - nearest(z), z]) if name != "plain" else z
                hits.append(m.classes[int(m.proba(x[None])[0].argmax())] == p["condition"])
            print(f"unseen species, {split} ({len(rows)} plants), {name}: condition {np.mean(hits):.3f}")
