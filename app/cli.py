"""The `wingbox` command line: serve (the default), bench, run.

Each subcommand's arguments and work live in their own module, imported only when used, so
`wingbox --help` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys


def _bench(args) -> int:
    if args.live:
        from .live_bench import bench_live, format_live

        figures = bench_live()
        print(json.dumps(figures) if args.json else format_live(figures))
        return 0
    if args.campaign:
        from .sequences.campaign import bench_campaign, format_campaign

        figures = bench_campaign()
        print(json.dumps(figures) if args.json else format_campaign(figures))
        return 0
    from . import bench

    figures = bench.bench_core()
    print(json.dumps(figures) if args.json else bench.format_core(figures))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wingbox", description="Operator console for the "
                                     "four-joint confined-space arm (inverse-Jacobian control).")
    sub = parser.add_subparsers(dest="command")

    from .serve_cli import add_serve_parser
    add_serve_parser(sub)

    b = sub.add_parser("bench", help="print speed figures (controller, simulation, live loop)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--live", action="store_true", help="measure the live control loop under load")
    b.add_argument("--campaign", action="store_true", help="time the whole offline campaign (wingbox run --all)")
    b.set_defaults(func=_bench)

    from .sequences.cli import add_run_parser
    add_run_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help"):
        argv = ["serve", *argv]  # plain `wingbox` serves
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
