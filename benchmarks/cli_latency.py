"""Where the wall time of one `rootscope skeleton` run goes: imports, read, skeleton, each output.

    python benchmarks/cli_latency.py skeleton SCAN --out DIR

Runs the command in this process with each phase wrapped in a timer and prints one line
on stderr (seconds). matplotlib's import is timed apart, before the run, so the PNG figure
is the drawing and encoding alone. Time the whole process too (`time rootscope skeleton
SCAN --out DIR`): the interpreter's start is about 0.02 s more.
"""

import sys
import time

T0 = time.perf_counter()
import rootscope.cli as cli  # noqa: E402

acc = {"import rootscope.cli": time.perf_counter() - T0}

import rootscope.outputs as outputs  # noqa: E402
import rootscope.render as render  # noqa: E402  (matplotlib is imported by its functions)


def wrap(mod, name: str, label: str) -> None:
    f = getattr(mod, name)

    def timed(*a, **k):
        s = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[label] = acc.get(label, 0.0) + time.perf_counter() - s

    setattr(mod, name, timed)


def main() -> None:
    wrap(cli, "load", "read")
    wrap(cli, "skeletonize", "skeleton")
    for n in ("write_rsml", "write_skeleton_ply", "write_traits_json", "write_roots_csv"):
        wrap(outputs, n, n)
    t = time.perf_counter()
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.collections  # noqa: F401
    import matplotlib.figure  # noqa: F401

    acc["import matplotlib (measured apart)"] = time.perf_counter() - t
    for mod in (render, outputs):  # outputs held its own reference before issue 18
        if hasattr(mod, "render_tree_png"):
            wrap(mod, "render_tree_png", "png (draw + encode)")
    t = time.perf_counter()
    cli.main(sys.argv[1:])
    acc["main total"] = time.perf_counter() - t
    print(" ".join(f"{k}={v:.3f}" for k, v in acc.items()), file=sys.stderr)


if __name__ == "__main__":
    main()
