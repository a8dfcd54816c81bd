"""The local pool stops at once on a signal, whichever of the process's threads the kernel hands it to."""

import signal
import threading
import time

import pytest

from vins_lerobot.study.executor import run_jobs


class Stop(Exception):
    pass


@pytest.mark.slow
def test_a_signal_that_one_of_the_pools_threads_receives_still_stops_the_run_at_once():
    def stop(signum, frame):
        raise Stop

    previous = signal.signal(signal.SIGUSR1, stop)
    # A process-directed signal may land on any thread that does not block it: here, on purpose, not the main one.
    timer = threading.Timer(3.0, lambda: signal.pthread_kill(threading.get_ident(), signal.SIGUSR1))
    start = time.monotonic()
    timer.start()
    try:
        with pytest.raises(Stop):
            for _ in run_jobs(time.sleep, [120, 120], workers=2):
                pass
    finally:
        timer.cancel()
        signal.signal(signal.SIGUSR1, previous)
    assert time.monotonic() - start < 60  # not after the jobs' 120 s
