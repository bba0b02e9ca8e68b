"""Experiment (issue 15): which classifier makes the calibrated reads.

Five-fold cross-validation on the benchmark's *training* plants (their extracted traits,
the corpus's cache ``extracted.json`` + ``extracted_tree.npz``), for the species (the
training species only), the root-system type and the growth condition: accuracy and
log-loss of the logistic regression the reads use (``corpus.reads.fit_logistic``) against
a random forest and gradient boosting, with the 25 evidence fields alone and with the
tree's distribution features too.

Usage: python benchmarks/experiments/reads_cv.py [DATASET]   (default data/benchmark)
"""

import json
import sys
from pathlib import Path

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
from sklearn.model_selection import StratifiedKFold, cross_val_predict

from rootscope.corpus.evidence import extracted_values
from rootscope.corpus.extract import read_tree
from rootscope.corpus.reads import Scaler, fit_logistic, plant_features, tree_read_features
from rootscope.dataset import read_manifest

ZERO_SHOT = ("crypsis_aculeata", "medicago_truncatula")
ds = Path(sys.argv[1] if len(sys.argv) > 1 else "data/benchmark")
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
