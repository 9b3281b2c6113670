"""Worker processes that end with the process that started them, and find the kernels compiled.

A pool's workers otherwise outlive a parent killed by SIGKILL and sit idle. Each worker runs
:func:`die_with_parent` first: on Linux the kernel sends it SIGTERM when its parent dies
(``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread polls the parent's id and ends the
worker once it changes. :func:`process_pool` starts compiling the kernels once, for all, before
its workers start (:func:`~torsionkit.nonlinear.warmup.ensure_compiled`), so that they load them
from numba's cache instead of each compiling them.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

from torsionkit.nonlinear.warmup import ensure_compiled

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


def process_pool(workers: int, progress: Callable[[str], None] | None = None):
    """Return a process pool of ``workers`` that end with this process.

    The kernels not yet compiled start compiling first, once for all (its jobs wait for the
    stages they need: :func:`~torsionkit.nonlinear.warmup.wait_for`); ``progress`` is told
    when they do (a cold cache).
    """
    ensure_compiled(progress, wait=False)
    return ProcessPoolExecutor(workers, initializer=die_with_parent)
