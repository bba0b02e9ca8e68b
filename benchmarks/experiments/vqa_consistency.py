"""Re-score the answers of an ``evaluate vqa`` report with the label-free verifier.

    python benchmarks/experiments/vqa_consistency.py docs/results/vqa.json --qa data/qa

Reports written before ``lm.evaluate.consistent`` existed hold every answer and its
whole-verifier reasons but not the consistency check; this reads the items back from the
corpus split and checks each answer as chat does (without the label), per kind.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from rootscope.corpus.verify import verify
from rootscope.lm.evaluate import consistent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("--qa", type=Path, default=Path("data/qa"))
    args = ap.parse_args()
    report = json.loads(args.report.read_text())
    split = report.get("split", "test")
    items = {}
    with open(args.qa / f"{split}.jsonl") as f:
        for line in f:
            it = json.loads(line)
            items[it["id"]] = it
    n, whole, cons = Counter(), Counter(), Counter()
    label_only = Counter()
    for rec in report["items"]:
        it, kind = items[rec["id"]], rec["kind"]
        n[kind] += 1
        reasons = verify(rec["answer"], it)
        whole[kind] += not reasons
        ok = consistent(rec["answer"], it)
        cons[kind] += ok
        if ok:
            label_only.update(reasons)
    total = sum(n.values())
    print(f"{args.report}: {total} answers")
    print(f"whole verifier {sum(whole.values()) / total:.3f}, consistent {sum(cons.values()) / total:.3f}")
    print("reasons of consistent answers that fail the whole verifier:", dict(label_only))
    for kind in sorted(n):
        print(f"  {kind}: n {n[kind]}, whole {whole[kind] / n[kind]:.2f}, consistent {cons[kind] / n[kind]:.2f}")


if __name__ == "__main__":
    main()
