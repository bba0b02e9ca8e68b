"""Streaming speed of the analyst: a 100-token answer on the demo scan's evidence.

    python benchmarks/analyst_speed.py [--model DIR] [--threads N] [--json OUT.json]

Loads the model (default: the shipped analyst: the pretrained base, cached, with its
adapter merged), skeletonizes the demo scan into a chat session, and streams answers of
exactly 100 new tokens (the end of answer is held back), timing the first piece on screen
and the whole answer. Targets on 2 cores: the first piece within 1.5 s, 100 tokens within
10 s.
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
    ap.add_argument("--free-decoding", action="store_true", help="decode without grounding (rootscope.lm.grounding)")
    ap.add_argument("--json", help="write the timings here")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's own)")
    args = ap.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)

    from rootscope.lm.analyst import Analyst
    from rootscope.lm.analyst import _prompt as chat_prompt
    from rootscope.lm.default import load_backend

    t0 = time.perf_counter()
    backend = load_backend(args.model, grounded=not args.free_decoding)
    load_s = time.perf_counter() - t0
    analyst = Analyst(backend=backend)
    analyst.add(DEMO)
    rows = []
    for q in QUESTIONS:
        prompt = chat_prompt(analyst.item(q))
        start = time.perf_counter()
        first = None
        pieces = []
        for piece in backend.generate(prompt, max_new_tokens=args.tokens, min_new_tokens=args.tokens):
            if first is None:
                first = time.perf_counter() - start
            pieces.append(piece)
        total = time.perf_counter() - start
        n_prompt = len(backend.tokenizer(backend.format(prompt))["input_ids"])
        n_new = len(backend.tokenizer("".join(pieces), add_special_tokens=False)["input_ids"])
        rows.append(
            {
                "question": q,
                "prompt_tokens": n_prompt,
                "new_tokens": n_new,  # the text re-tokenized: within a token or two of those generated
                "first_piece_s": round(first or 0.0, 3),
                "total_s": round(total, 3),
            }
        )
        print(f"{q!r}: prompt {n_prompt} tokens, first piece {first:.3f} s, {n_new} tokens in {total:.2f} s")
    med = statistics.median(r["total_s"] for r in rows)
    first = statistics.median(r["first_piece_s"] for r in rows)
    print(
        f"median first piece {first:.2f} s (target 1.5 s), {med:.2f} s for {args.tokens} tokens (target 10 s); "
        f"model load {load_s:.2f} s"
    )
    if args.json:
        out = {"rows": rows, "median_first_piece_s": first, "median_total_s": med, "load_s": round(load_s, 3)}
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
