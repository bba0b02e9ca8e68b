"""Streaming speed of the analyst: a 100-token answer on the demo scan's evidence.

    python benchmarks/analyst_speed.py [--model DIR] [--json OUT.json]

Loads the model (default: the shipped analyst), skeletonizes the demo scan into a chat
session, and streams answers of exactly 100 new tokens (the end of answer is held back),
timing the first piece and the whole answer. Target: under 3 s for 100 tokens on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

DEMO = Path(__file__).resolve().parents[1] / "src" / "rootscope" / "data" / "demo_root.ply"
QUESTIONS = (
    "What is the total root length?",
    "How deep does this root system reach?",
    "Which value does the root count of this plant take?",
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model directory (default: the shipped analyst)")
    ap.add_argument("--tokens", type=int, default=100)
    ap.add_argument("--json", help="write the timings here")
    args = ap.parse_args()

    from rootscope.lm.analyst import Analyst
    from rootscope.lm.analyst import _prompt as chat_prompt
    from rootscope.lm.default import load_backend

    t0 = time.perf_counter()
    backend = load_backend(args.model)
    load_s = time.perf_counter() - t0
    analyst = Analyst(backend=backend)
    analyst.add(DEMO)
    rows = []
    for q in QUESTIONS:
        prompt = chat_prompt(analyst.item(q))
        start = time.perf_counter()
        first = None
        for _ in backend.generate(prompt, max_new_tokens=args.tokens, min_new_tokens=args.tokens):
            if first is None:
                first = time.perf_counter() - start
        total = time.perf_counter() - start
        n_prompt = len(backend.tokenizer(backend.format(prompt))["input_ids"])
        rows.append(
            {
                "question": q,
                "prompt_tokens": n_prompt,
                "new_tokens": args.tokens,
                "first_piece_s": round(first or 0.0, 3),
                "total_s": round(total, 3),
            }
        )
        print(f"{q!r}: prompt {n_prompt} tokens, first piece {first:.3f} s, {args.tokens} tokens in {total:.2f} s")
    med = statistics.median(r["total_s"] for r in rows)
    print(f"median {med:.2f} s for {args.tokens} tokens (target < 3 s); model load {load_s:.2f} s")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"rows": rows, "median_total_s": med, "load_s": round(load_s, 3)}, indent=2) + "\n"
        )


if __name__ == "__main__":
    main()
