"""Child processes that die with their parent, however it ends (SIGKILL included).

A served Rerun viewer (:mod:`wristsim.viz.server`) and a sweep's worker processes
(:mod:`optim.scale.executors`) must not outlive the command that started them: a killed
``wristsim optimize --serve`` would otherwise leave the viewer listening on its ports, and a
killed sweep its workers computing for nobody.

- :func:`set_parent_death_signal` (Linux): ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through
  :mod:`ctypes`, so that the kernel kills the process when its parent dies. Safe to call
  between ``fork`` and ``exec`` (``subprocess.Popen(preexec_fn=...)``): it survives the
  ``exec`` of a program such as the ``rerun`` binary. The kernel sends it when the *thread*
  that started the child exits: start such children from a thread that lives as long as
  they should (the main thread).
- :func:`watch_parent`: a daemon thread in a Python child that ends the process once its
  parent is gone (its parent pid changes); the backstop where ``prctl`` is not available.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent", "set_parent_death_signal", "watch_parent"]

_PR_SET_PDEATHSIG = 1       # <linux/prctl.h>
_WATCH_PERIOD_S = 0.5       # [s] between two looks at the parent pid


def _load_prctl():
    """libc's ``prctl`` on Linux, else None; loaded once, in the parent (no ``dlopen``
    between ``fork`` and ``exec``)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()


def set_parent_death_signal(parent_pid: int) -> bool:
    """Have the kernel SIGKILL this process when its parent dies (Linux; else a no-op).

    Parameters
    ----------
    parent_pid : int
        The pid of the parent as the parent saw it before starting the child: if the
        parent died before the signal was armed, this process exits at once (status 1).

    Returns
    -------
    bool
        Whether the signal is armed (False off Linux or without a C library).
    """
    armed = _PRCTL is not None and _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    if os.getppid() != parent_pid:          # the parent is already gone
        os._exit(1)
    return armed


def watch_parent(parent_pid: int, period_s: float = _WATCH_PERIOD_S) -> threading.Thread:
    """Start a daemon thread that ends this process (``os._exit(1)``) once the parent is
    gone, i.e. once ``os.getppid()`` is no longer ``parent_pid``; returns the thread."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(period_s)
        os._exit(1)

    t = threading.Thread(target=watch, name="watch-parent", daemon=True)
    t.start()
    return t


def die_with_parent(parent_pid: int) -> None:
    """Both: :func:`set_parent_death_signal` and :func:`watch_parent` (for Python children,
    e.g. a process pool's ``initializer``)."""
    set_parent_death_signal(parent_pid)
    watch_parent(parent_pid)
