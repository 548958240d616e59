"""The output folder's lock: one run at a time writes a folder's ledger.

:class:`FolderLock` is held by ``optimize``, ``compare``, ``sweep`` and ``methods``
(:func:`optim.paper.session.optimize`, :func:`optim.paper.compare.compare`,
:func:`optim.scale.sweep.run_sweep`, :func:`optim.scale.methods.methods_comparison`) from
before they open the ledger until they are done. Readers (``report``, ``table1-ci``) take
no lock: the ledger's WAL mode lets them read while a run writes.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import ClassVar

from optim.ledger import LedgerError

try:
    import fcntl
except ImportError:             # not POSIX: no folder lock
    fcntl = None

__all__ = ["LOCK_NAME", "FolderBusy", "FolderLock"]

#: The output folder's lock file (:class:`FolderLock`).
LOCK_NAME = "ledger.lock"


class FolderBusy(LedgerError):
    """Another process runs in the output folder (it holds :data:`LOCK_NAME`'s lock)."""


class FolderLock:
    """The output folder's exclusive lock, held for a run's life (a context manager).

    ``flock`` on ``DIR/ledger.lock`` (its text: the holder's pid): a second run on the same
    folder in another process is refused (:class:`FolderBusy`) instead of writing the same
    ledger. The kernel drops the lock when its holder dies, SIGKILL included; the file is
    removed on release. Re-entrant within one process (``methods`` runs a sweep inside).
    """

    _held: ClassVar[dict[Path, list[int]]] = {}     # folder -> [fd, depth]

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder).resolve()
        self.path = self.folder / LOCK_NAME

    def __enter__(self) -> FolderLock:
        if self.folder in self._held:
            self._held[self.folder][1] += 1
        elif fcntl is not None:
            self._held[self.folder] = [self._acquire(), 1]
        return self

    def _acquire(self) -> int:
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise FolderBusy(f"{self.folder}: another wristsim run (pid {holder}) is "
                                 "using this folder; wait for it to end or choose another "
                                 "--out") from None
            try:                        # still the file at the path (not one just removed)?
                if os.fstat(fd).st_ino == os.stat(self.path).st_ino:
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                    return fd
            except FileNotFoundError:
                pass
            os.close(fd)

    def __exit__(self, *exc: object) -> None:
        held = self._held.get(self.folder)
        if held is None:
            return
        held[1] -= 1
        if held[1] == 0:
            del self._held[self.folder]
            self.path.unlink(missing_ok=True)       # while still locked: no one else holds it
            os.close(held[0])
