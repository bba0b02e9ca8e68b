"""The reads alone (the ``classical`` row of ``rootscope evaluate vqa``) on corpora, without
the language model: MC, DA and per kind on a split's items, all of them and the
``--limit-per-kind`` selection the evaluation answers. Compares corpora that differ only in
their reads (issue 15: boosted system and condition reads).

    python benchmarks/experiments/reads_alone.py QA_DIR... [--limit-per-kind 30]
"""

import sys

from rootscope.lm.evaluate import read_items, reads_alone, select


def line(name, s):
    kinds = " ".join(f"{k} {v.get('mc', v.get('da', 0.0)):.3f}" for k, v in s["by_kind"].items())
    parts = " ".join(f"{p} {s[f'mc_{p}']:.3f} / {s[f'da_{p}']:.3f}" for p in ("fewshot", "zeroshot"))
    return f"{name}: MC {s['mc']:.3f} DA {s['da']:.3f} ({s['n_mc']} / {s['n_da']} items), {parts} | {kinds}"


def main(argv):
    limit = 30
    if "--limit-per-kind" in argv:
        i = argv.index("--limit-per-kind")
        limit = int(argv[i + 1])
        del argv[i : i + 2]
    for qa in argv:
        items = read_items(qa, "test")
        print(line(f"{qa} all", reads_alone(items)))
        print(line(f"{qa} {limit} per kind", reads_alone(select(items, limit))))


if __name__ == "__main__":
    main(sys.argv[1:])
