"""Heavy analysis away from the live control thread.

A live run executes in the server's interpreter, beside the control thread; a second of pure
Python number crunching there (the ideal-arm overlay, a least-squares fit) would take the GIL
from the loop and make its ticks late. On a live station such work runs in a fresh worker
process; offline, where the whole run already is a worker, it runs in place.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, TypeVar

T = TypeVar("T")


def compute(station, fn: Callable[..., T], *args) -> T:
    """fn(*args), in a worker process if `station` drives the live arm. fn must be picklable."""
    if not getattr(station, "live", False):
        return fn(*args)
    station.check_cancelled()
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()
