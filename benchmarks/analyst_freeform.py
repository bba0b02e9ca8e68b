"""The analyst on thirty free-form questions (none of the corpus's seven kinds).

    python benchmarks/analyst_freeform.py [--model DIR] [--dataset DIR] [--json OUT.json] [--markdown OUT.md]

Loads the demo scan and, for the two-plant questions, one test plant of the benchmark
data set beside it (``data/benchmark`` by default; without it the demo scan's RSML-free
twin, a second copy of the demo), asks every question of
``benchmarks/data/freeform_questions.json`` once (``Analyst.ask``: one retry when the
verifier fails, as in chat) and reports the share of answers the verifier passes and the
share with no number outside a cited field, with every answer as it came out.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "src" / "rootscope" / "data" / "demo_root.ply"
QUESTIONS = ROOT / "benchmarks" / "data" / "freeform_questions.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model directory (default: the shipped analyst)")
    ap.add_argument("--dataset", default=str(ROOT / "data" / "benchmark"))
    ap.add_argument("--json")
    ap.add_argument("--free-decoding", action="store_true", help="decode without grounding (rootscope.lm.grounding)")
    ap.add_argument("--markdown")
    args = ap.parse_args()

    from rootscope.dataset import read_manifest
    from rootscope.lm.analyst import Analyst
    from rootscope.lm.default import load_backend

    backend = load_backend(args.model, grounded=not args.free_decoding)
    one = Analyst(backend=backend)
    one.add(DEMO)
    two = Analyst(backend=backend)
    two.add(DEMO)
    ds = Path(args.dataset)
    if (ds / "manifest.csv").is_file():
        row = next(r for r in read_manifest(ds) if r["split"] == "test")
        two.add(ds / row["plant_id"] / "truth.rsml")
    else:
        two.add(DEMO)
    qs = json.loads(QUESTIONS.read_text())["questions"]
    rows = []
    t0 = time.perf_counter()
    for q in qs:
        a = one if q["plants"] == 1 else two
        t1 = time.perf_counter()
        reply = a.ask(q["q"])
        reasons = reply.reasons
        traceable = "unknown_reference" not in reasons and "number_outside_reference" not in reasons
        rows.append(
            {
                "question": q["q"],
                "plants": q["plants"],
                "kind": a.item(q["q"])["kind"],
                "raw": reply.raw,
                "text": reply.text,
                "reasons": reasons,
                "passed": not reasons,
                "traceable": traceable,
                "retried": reply.retried,
                "seconds": round(time.perf_counter() - t1, 2),
            }
        )
        print(f"[{'ok' if not reasons else ','.join(reasons)}] {q['q']}\n{reply.text}\n", flush=True)
    passed = sum(r["passed"] for r in rows) / len(rows)
    traced = sum(r["traceable"] for r in rows) / len(rows)
    print(
        f"{len(rows)} questions: verifier passed {passed:.2f}, no number outside a cited field {traced:.2f} "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    out = {
        "n": len(rows),
        "verifier_pass": round(passed, 3),
        "traceable": round(traced, 3),
        "rows": rows,
        "model": str(getattr(backend, "model_dir", args.model)),
    }
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    if args.markdown:
        lines = [
            f"Verifier passed {passed:.2f}; no number outside a cited field {traced:.2f}; {len(rows)} questions.",
            "",
        ]
        for r in rows:
            lines += [
                f"**{r['question']}** ({r['plants']} plant(s); {'passed' if r['passed'] else ', '.join(r['reasons'])})",
                "",
                "```",
                r["text"],
                "```",
                "",
            ]
        Path(args.markdown).write_text("\n".join(lines))


if __name__ == "__main__":
    main()
