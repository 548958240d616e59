"""Optional real-time scheduling of the control loop's thread: ``SCHED_FIFO`` and ``mlockall``.

A loop thread under ``SCHED_FIFO`` runs as soon as its sleep ends, ahead of every normal
thread of the host (the kernel still keeps 5 % of each second for the others:
``/proc/sys/kernel/sched_rt_runtime_us``); ``mlockall(MCL_CURRENT | MCL_FUTURE)`` keeps the
process's memory resident, so that no page fault stalls a cycle. Either needs a permission the
process may not have (``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO`` limit for the first,
``CAP_IPC_LOCK`` or a large ``RLIMIT_MEMLOCK`` for the second): :func:`probe` says what this
process may use (``wristsim rig check`` prints it), and :class:`RealtimeScheduling` (``rig trial
--rt-priority N``, ``rig optimize --rt-priority N``) takes what it may for one movement and gives
it back after, reporting what it got. Linux only; elsewhere nothing is granted.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import resource
import threading
from dataclasses import dataclass

__all__ = ["RealtimeScheduling", "RealtimeStatus", "parse_priority", "probe"]

_MCL_CURRENT, _MCL_FUTURE = 1, 2


def _libc():
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


_LIBC = _libc()


@dataclass(frozen=True)
class RealtimeStatus:
    """What the loop's thread got (or, from :func:`probe`, may get).

    Attributes
    ----------
    sched_fifo : bool
        The thread runs (may run) under ``SCHED_FIFO``.
    priority : int
        Its ``SCHED_FIFO`` priority (from :func:`probe`: the highest it may take; 0: none).
    memory_locked : bool
        ``mlockall`` succeeded (may succeed).
    detail : str
        Why not, when one of them is refused ("" when both are granted).
    """

    sched_fifo: bool
    priority: int
    memory_locked: bool
    detail: str

    def describe(self, possible: bool = False) -> str:
        """One line: what the loop got (``SCHED_FIFO priority 50, memory locked``) or, for a
        :func:`probe` (``possible``), what it may get."""
        if possible:
            parts = [f"SCHED_FIFO up to priority {self.priority}" if self.sched_fifo
                     else "no SCHED_FIFO",
                     "mlockall permitted" if self.memory_locked else "no mlockall"]
        else:
            parts = [f"SCHED_FIFO priority {self.priority}" if self.sched_fifo
                     else "normal scheduling (SCHED_OTHER)",
                     "memory locked" if self.memory_locked else "memory not locked"]
        return ", ".join(parts) + (f" ({self.detail})" if self.detail else "")

    def as_dict(self) -> dict:
        """The attributes as a dict (``rig check --json``)."""
        return {"sched_fifo": self.sched_fifo, "priority": self.priority,
                "memory_locked": self.memory_locked, "detail": self.detail}


def _set_fifo(priority: int) -> str:
    """Put the calling thread under SCHED_FIFO at ``priority``; "" or why not."""
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO: not available on this system"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return f"SCHED_FIFO: {exc.strerror} (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {priority})"
    return ""


def _lock_memory() -> str:
    """``mlockall(MCL_CURRENT | MCL_FUTURE)``; "" or why not."""
    if _LIBC is None:
        return "mlockall: no C library"
    if _LIBC.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        limit = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0]
        return (f"mlockall: {os.strerror(err)} (needs CAP_IPC_LOCK or RLIMIT_MEMLOCK above "
                f"the process's size; it is {limit if limit >= 0 else 'unlimited'} bytes)")
    return ""


def _unlock_memory() -> None:
    if _LIBC is not None:
        _LIBC.munlockall()


_CAP_IPC_LOCK = 14          # <linux/capability.h>


def _may_lock_memory() -> str:
    """"" if ``mlockall`` of this process would be allowed (without locking anything: a lock
    of all the process's pages would make them resident), else why not."""
    limit = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0]
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            fields = dict(line.split(":", 1) for line in fh if ":" in line)
        cap = int(fields["CapEff"].strip(), 16)
        size = int(fields["VmSize"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return "mlockall: cannot read /proc/self/status"
    if cap >> _CAP_IPC_LOCK & 1 or limit == resource.RLIM_INFINITY or limit >= size:
        return ""
    return (f"mlockall: not permitted (no CAP_IPC_LOCK, RLIMIT_MEMLOCK {limit} bytes below "
            f"the process's {size} bytes)")


def probe() -> RealtimeStatus:
    """Whether this process may use SCHED_FIFO and mlockall (SCHED_FIFO tried in a
    short-lived thread, so the caller's scheduling never changes; mlockall from the
    process's capability and limit, so that nothing is locked)."""
    top = os.sched_get_priority_max(os.SCHED_FIFO) if hasattr(os, "SCHED_FIFO") else 0
    result: list[str] = []

    def attempt() -> None:
        result.append(_set_fifo(top) if top > 0 else "SCHED_FIFO: not available")

    t = threading.Thread(target=attempt, name="probe-sched-fifo")
    t.start()
    t.join()
    fifo_why = result[0]
    lock_why = _may_lock_memory()
    detail = "; ".join(w for w in (fifo_why, lock_why) if w)
    return RealtimeStatus(not fifo_why, top if not fifo_why else 0, not lock_why, detail)


def parse_priority(text: str) -> int:
    """A SCHED_FIFO priority (1-99) from the command line (an ``argparse`` type)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= 99:
        raise argparse.ArgumentTypeError(f"a SCHED_FIFO priority is 1-99, got {value}")
    return value


class RealtimeScheduling:
    """SCHED_FIFO at ``priority`` for the calling thread and mlockall, for a ``with`` block.

    Parameters
    ----------
    priority : int or None
        ``SCHED_FIFO`` priority (1-99); None: change nothing (normal scheduling).

    Attributes
    ----------
    status : RealtimeStatus
        What the block got (set on entry).
    """

    def __init__(self, priority: int | None) -> None:
        if priority is not None and not 1 <= priority <= 99:
            raise ValueError(f"a SCHED_FIFO priority is 1-99, got {priority}")
        self.priority = priority
        self.status = RealtimeStatus(False, 0, False, "not asked for")
        self._previous: tuple[int, os.sched_param] | None = None
        self._locked = False

    def __enter__(self) -> RealtimeScheduling:
        if self.priority is None:
            return self
        if hasattr(os, "sched_getscheduler"):
            self._previous = (os.sched_getscheduler(0), os.sched_getparam(0))
        fifo_why = _set_fifo(self.priority)
        lock_why = _lock_memory()
        self._locked = not lock_why
        self.status = RealtimeStatus(not fifo_why, self.priority if not fifo_why else 0,
                                     self._locked,
                                     "; ".join(w for w in (fifo_why, lock_why) if w))
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            policy, param = self._previous
            try:
                os.sched_setscheduler(0, policy, param)
            except OSError:
                pass
            self._previous = None
        if self._locked:
            _unlock_memory()
            self._locked = False
