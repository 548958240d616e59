"""The CiA 402 drive state machine: states, statusword, controlword (driver and emulator).

One table for both sides of the bus: the driver (:mod:`hardware.epos`) reads the state from
the statusword (0x6041) and sends controlword (0x6040) commands; the emulated drive
(:mod:`hardware.emulator.epos`) decodes the same commands and reports each state with the
statusword of this table.

=========================  ===========  =========  =========================================
state                      mask         value      notes
=========================  ===========  =========  =========================================
NOT READY TO SWITCH ON     0x4F         0x00
SWITCH ON DISABLED         0x4F         0x40       after power-up, disable voltage, reset
READY TO SWITCH ON         0x6F         0x21       after shutdown
SWITCHED ON                0x6F         0x23       after switch on
OPERATION ENABLED          0x6F         0x27       current flows
QUICK STOP ACTIVE          0x6F         0x07       after quick stop while enabled
FAULT REACTION ACTIVE      0x4F         0x0F
FAULT                      0x4F         0x08       left by a rising edge of controlword bit 7
=========================  ===========  =========  =========================================

The first state whose ``statusword & mask == value`` is the one reported. A device in a state
reports the statusword ``value`` (:data:`STATUSWORD`; the bits outside the mask clear).

Controlword commands (bits 0-3 and 7), decoded by ``controlword & mask == value`` in this
order: disable voltage (0x82, 0x00), quick stop (0x86, 0x02), shutdown (0x87, 0x06), switch
on / disable operation (0x8F, 0x07), enable operation (0x8F, 0x0F); fault reset is the rising
edge of bit 7 (0x80).
"""

from __future__ import annotations

__all__ = [
    "COMMANDS",
    "CW_DISABLE_OPERATION",
    "CW_DISABLE_VOLTAGE",
    "CW_ENABLE_OPERATION",
    "CW_FAULT_RESET",
    "CW_QUICK_STOP",
    "CW_SHUTDOWN",
    "CW_SWITCH_ON",
    "DISABLE_VOLTAGE",
    "ENABLE_OPERATION",
    "FAULT",
    "FAULT_REACTION_ACTIVE",
    "NOT_READY_TO_SWITCH_ON",
    "OPERATION_ENABLED",
    "QUICK_STOP",
    "QUICK_STOP_ACTIVE",
    "READY_TO_SWITCH_ON",
    "SHUTDOWN",
    "STATES",
    "STATUSWORD",
    "SWITCHED_ON",
    "SWITCH_ON",
    "SWITCH_ON_DISABLED",
    "controlword_command",
    "statusword_state",
]

# -- states ------------------------------------------------------------------------------------
NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
READY_TO_SWITCH_ON = "READY TO SWITCH ON"
SWITCHED_ON = "SWITCHED ON"
OPERATION_ENABLED = "OPERATION ENABLED"
QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
FAULT = "FAULT"

#: ``(name, mask, value)`` of every state, in decoding order (first match wins)
STATES: tuple[tuple[str, int, int], ...] = (
    (NOT_READY_TO_SWITCH_ON, 0x4F, 0x00),
    (SWITCH_ON_DISABLED, 0x4F, 0x40),
    (READY_TO_SWITCH_ON, 0x6F, 0x21),
    (SWITCHED_ON, 0x6F, 0x23),
    (OPERATION_ENABLED, 0x6F, 0x27),
    (QUICK_STOP_ACTIVE, 0x6F, 0x07),
    (FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (FAULT, 0x4F, 0x08),
)

#: the statusword (0x6041) a device in each state reports
STATUSWORD: dict[str, int] = {name: value for name, _, value in STATES}

# -- controlword -------------------------------------------------------------------------------
CW_SHUTDOWN = 0x06
CW_SWITCH_ON = 0x07
CW_ENABLE_OPERATION = 0x0F
CW_DISABLE_OPERATION = 0x07
CW_QUICK_STOP = 0x02
CW_DISABLE_VOLTAGE = 0x00
CW_FAULT_RESET = 0x80             #: fault reset: the rising edge of bit 7

DISABLE_VOLTAGE = "DISABLE VOLTAGE"
QUICK_STOP = "QUICK STOP"
SHUTDOWN = "SHUTDOWN"
SWITCH_ON = "SWITCH ON"            #: also "disable operation" (the same bits)
ENABLE_OPERATION = "ENABLE OPERATION"

#: ``(name, mask, value)`` of the controlword commands, in decoding order (first match wins)
COMMANDS: tuple[tuple[str, int, int], ...] = (
    (DISABLE_VOLTAGE, 0x82, 0x00),
    (QUICK_STOP, 0x86, 0x02),
    (SHUTDOWN, 0x87, 0x06),
    (SWITCH_ON, 0x8F, 0x07),
    (ENABLE_OPERATION, 0x8F, 0x0F),
)


def statusword_state(statusword: int) -> str:
    """The CiA 402 state a statusword reports.

    Parameters
    ----------
    statusword : int
        Object 0x6041 (u16).

    Returns
    -------
    str
        One of the names of :data:`STATES`, or ``"UNKNOWN"``.
    """
    for name, mask, value in STATES:
        if statusword & mask == value:
            return name
    return "UNKNOWN"


def controlword_command(controlword: int) -> str | None:
    """The state-machine command a controlword carries (fault reset aside).

    Parameters
    ----------
    controlword : int
        Object 0x6040 (u16).

    Returns
    -------
    str or None
        One of the names of :data:`COMMANDS`, or None (e.g. bit 7 alone: a fault reset,
        which is an edge and needs the previous controlword).
    """
    for name, mask, value in COMMANDS:
        if controlword & mask == value:
            return name
    return None
