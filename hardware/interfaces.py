"""The python-can interfaces a rig session runs on (``hardware.interface``).

- any interface of python-can (``socketcan`` with channel ``can0`` on the rig): the real rig;
- ``virtual`` (:data:`VIRTUAL`): the emulated rig (:mod:`hardware.emulator`) in the session's
  own process, on python-can's virtual bus;
- ``unix`` (:data:`UNIX`): the same emulated rig in a child process
  (:mod:`hardware.emulator.process`), on a CAN bus over a Unix-domain socket
  (:mod:`hardware.localbus`).

This module imports nothing heavy: the command line asks it before any bus is opened.
"""

from __future__ import annotations

from wristsim.config import Config

__all__ = ["EMULATED_INTERFACES", "UNIX", "VIRTUAL", "is_emulated"]

VIRTUAL = "virtual"
UNIX = "unix"
#: the interfaces on which the emulated rig answers: in this process, or in a child process
EMULATED_INTERFACES = (VIRTUAL, UNIX)


def is_emulated(cfg: Config) -> bool:
    """Whether ``hardware.interface`` is one of the emulated rig's (:data:`EMULATED_INTERFACES`).
    """
    return cfg.hardware.interface in EMULATED_INTERFACES
