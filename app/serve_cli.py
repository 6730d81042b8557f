"""Arguments of `wingbox serve` (kept light: the server itself is imported only to run)."""

from __future__ import annotations


def add_serve_parser(sub) -> None:
    p = sub.add_parser("serve", help="start the console: API, control thread and 3D view")
    p.set_defaults(func=_serve)


def _serve(args) -> int:
    raise SystemExit("wingbox serve: not built yet (issue: live console service)")
