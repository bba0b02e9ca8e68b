"""Where the wall time of one `rootscope skeleton` run goes: imports, read, skeleton, each output.

    python benchmarks/cli_latency.py skeleton SCAN --out DIR

Runs the command in this process with each phase wrapped in a timer and prints one line
on stderr (seconds). With two cores the PNG is drawn by `rootscope.drawer`'s second
process while the other files are written, and "wait for the picture" is the time this
process then still waits for it. With `ROOTSCOPE_DRAW_IN_PROCESS=1` (or one core) the
picture is drawn here: matplotlib's import is then timed apart, before the run, so the PNG
figure is the drawing and encoding alone. Time the whole process too (`time rootscope
skeleton SCAN --out DIR`): the interpreter's start and exit are about 0.05-0.1 s more.
"""

import sys
import time

T0 = time.perf_counter()
import rootscope.cli as cli  # noqa: E402

acc = {"import rootscope.cli": time.perf_counter() - T0}

import rootscope.drawer as drawer  # noqa: E402
import rootscope.outputs as outputs  # noqa: E402
import rootscope.render as render  # noqa: E402  (matplotlib is imported by its functions)


def wrap(owner, name: str, label: str) -> None:
    f = getattr(owner, name)

    def timed(*a, **k):
        s = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[label] = acc.get(label, 0.0) + time.perf_counter() - s

    setattr(owner, name, timed)


def main() -> None:
    wrap(cli, "load", "read")
    wrap(cli, "skeletonize", "skeleton")
    for n in ("write_rsml", "write_skeleton_ply", "write_traits_json", "write_roots_csv"):
        wrap(outputs, n, n)
    if drawer.available():  # a scan of the contraction's budget or more draws in the second process
        wrap(drawer.Drawer, "draw", "send the picture")
        wrap(drawer.Drawer, "_wait", "wait for the picture")
    else:
        t = time.perf_counter()
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.collections  # noqa: F401
        import matplotlib.figure  # noqa: F401

        acc["import matplotlib (measured apart)"] = time.perf_counter() - t
        wrap(render, "render_tree_png", "png (draw + encode)")
    t = time.perf_counter()
    cli.main(sys.argv[1:])
    acc["main total"] = time.perf_counter() - t
    print(" ".join(f"{k}={v:.3f}" for k, v in acc.items()), file=sys.stderr)


if __name__ == "__main__":
    main()
