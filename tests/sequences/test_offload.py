"""Heavy analysis of a live run happens outside the server's interpreter."""

import os

import pytest

from app.sequences import offload
from app.sequences.base import CancelToken, Cancelled


class FakeStation:
    def __init__(self, live):
        self.live = live
        self.token = CancelToken()

    def check_cancelled(self):
        self.token.raise_if_cancelled()


def test_offline_station_computes_in_place():
    assert offload.compute(FakeStation(False), os.getpid) == os.getpid()


def test_live_station_computes_in_another_process():
    pid = offload.compute(FakeStation(True), os.getpid)
    assert isinstance(pid, int) and pid != os.getpid()
    assert offload.compute(FakeStation(True), divmod, 17, 5) == (3, 2)


def test_a_cancelled_live_run_does_not_start_the_work():
    station = FakeStation(True)
    station.token.cancel()
    with pytest.raises(Cancelled):
        offload.compute(station, os.getpid)
