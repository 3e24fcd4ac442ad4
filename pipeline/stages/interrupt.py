"""SIGINT and SIGTERM as one clean exit: worker processes killed, temporary files removed, no half result.

``interruptible()`` (the CLI wraps every command in it) turns the first SIGINT or SIGTERM into an
:class:`Interrupted` exception in the main thread, after killing the worker processes this process
started (``multiprocessing`` children: the estimation pool), so that every ``finally`` runs (staging
folders and temporary files are removed) and no worker outlives the command.  ``signals_held()``
defers both signals over a few system calls that must not be cut (publishing a result set).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The command was interrupted by ``signum``; the exit code is 128 + signum (shell convention)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def kill_workers() -> int:
    """SIGKILL every live child process of ours (pool workers hold nothing worth saving); returns how many."""
    children = multiprocessing.active_children()
    for child in children:
        child.kill()
    for child in children:
        child.join(timeout=5.0)
    return len(children)


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Within the block the first SIGINT/SIGTERM kills our workers and raises Interrupted (later ones wait)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    owner = os.getpid()
    state = {"raised": False}

    def handler(signum, frame):
        if os.getpid() != owner:  # a forked worker inherited the handler: leave at once, silently
            os._exit(128 + signum)
        if state["raised"]:
            return  # already unwinding: let the clean-up finish
        state["raised"] = True
        kill_workers()
        raise Interrupted(signum)

    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Defer SIGINT and SIGTERM until the block has run (they are delivered right after it)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
