"""Bounded time for a call that might hang: SIGALRM turns a hang into a test failure."""

from __future__ import annotations

import contextlib
import signal


class TooSlow(Exception):
    """The bounded call did not finish in time."""


@contextlib.contextmanager
def time_limit(seconds: float):
    """Raise TooSlow if the body runs longer than ``seconds`` (main thread only, POSIX)."""

    def _alarm(signum, frame):
        raise TooSlow(f"took longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
