"""The `rootscope` command: a thin layer that parses, calls the library, shows progress."""

from __future__ import annotations

import argparse
import sys

from .errors import RootscopeError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rootscope",
        description="3D plant root phenotyping: point cloud -> skeleton, root tree, traits, RSML.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    from .simulation.cli import register as register_simulate

    register_simulate(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RootscopeError as e:
        print(f"rootscope: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rootscope: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
