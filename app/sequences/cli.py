"""Arguments of `wingbox run` (kept light: sequences are imported only to run)."""

from __future__ import annotations


def add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run a lab test sequence offline and write its results")
    p.set_defaults(func=_run)


def _run(args) -> int:
    raise SystemExit("wingbox run: not built yet (issue: test sequences)")
