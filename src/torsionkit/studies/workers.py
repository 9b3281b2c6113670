"""Worker processes that end with the process that started them.

A pool's workers otherwise outlive a parent killed by SIGKILL and sit idle. Each worker runs
:func:`die_with_parent` first: on Linux the kernel sends it SIGTERM when its parent dies
(``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread polls the parent's id and ends the
worker once it changes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import threading
import time

_PR_SET_PDEATHSIG = 1
POLL = 1.0
"""Seconds between two looks at the parent where the kernel cannot be asked. [s]"""


def _kernel_signal() -> bool:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
    except (OSError, AttributeError, TypeError):
        return False


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(POLL)
    os._exit(1)


def die_with_parent() -> None:
    """Make this process end when its parent does (a pool's ``initializer``)."""
    parent = os.getppid()
    if not _kernel_signal():
        threading.Thread(target=_watch, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
