"""The `wingbox` command line."""

from __future__ import annotations

import argparse
import json
import sys


def _bench(args) -> int:
    from . import bench

    figures = bench.bench_core()
    if args.json:
        print(json.dumps(figures))
    else:
        print(bench.format_core(figures))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wingbox", description="Operator console for the "
                                     "four-joint confined-space arm (inverse-Jacobian control).")
    sub = parser.add_subparsers(dest="command")
    b = sub.add_parser("bench", help="print speed figures (controller, simulation)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
