"""The EPOS 24/5 object dictionary and PDO layout: what the driver and the emulator share.

The objects used (first-generation EPOS, a CiA 402 device; values from the rig's exported EPOS
configuration where it has them):

=========  =====================================  ======  ==========================================
index      object                                 type    use
=========  =====================================  ======  ==========================================
0x1016:01  consumer heartbeat time                u32     master id << 16 | ms, written at start-up
0x1017     producer heartbeat time                u16 ms  written at start-up (0 in the rig's file)
0x1018     identity (vendor 0xFB = Maxon)         u32     read by ``wristsim rig check``
0x2003:01  software version (0x2032 on the rig)   u16     read by ``wristsim rig check``
0x2030     current mode setting value             i16 mA  RPDO 1 (the current command)
0x6040     controlword                            u16     RPDO 1, and SDO during start-up
0x6041     statusword                             u16     TPDO 1
0x6060     modes of operation                     i8      -3 = current mode, written directly
0x6064     position actual value                  i32 qc  TPDO 1
0x606C     velocity actual value                  i32 rpm TPDO 2
0x6078     current actual value                   i16 mA  TPDO 1
0x6410:01  continuous current limit (5000 mA)     u16 mA  read by ``wristsim rig check``
0x6410:02  output current limit (10000 mA)        u16 mA  read by ``wristsim rig check``
=========  =====================================  ======  ==========================================

PDOs (set up by :meth:`hardware.epos.EposDriver.configure` over SDO): TPDO 1 (0x180 + id,
synchronous, transmission type 1) maps position, current and statusword, as the rig's
configuration does; TPDO 2 (0x280 + id, synchronous) maps the velocity; RPDO 1 (0x200 + id,
asynchronous, type 255, applied on arrival as in the rig's configuration) maps the current set
value and the controlword.
"""

from __future__ import annotations

import struct

from canopen.objectdictionary import ObjectDictionary, ODRecord, ODVariable
from canopen.objectdictionary import datatypes as dt

from hardware.cia402 import STATUSWORD, SWITCH_ON_DISABLED

__all__ = [
    "MODE_CURRENT",
    "RPDO1_FORMAT",
    "RPDO1_MAP",
    "TPDO1_FORMAT",
    "TPDO1_MAP",
    "TPDO2_FORMAT",
    "TPDO2_MAP",
    "epos_object_dictionary",
]

MODE_CURRENT = -3                 #: 0x6060: Maxon current mode (set value in 0x2030, mA)

#: byte layouts of the PDOs (little endian, CANopen): position i32, current i16, statusword u16
TPDO1_FORMAT = struct.Struct("<ihH")
TPDO2_FORMAT = struct.Struct("<i")          #: velocity actual value, rpm
RPDO1_FORMAT = struct.Struct("<hH")         #: current set value mA, controlword

#: ``(index, bits)`` of the objects each PDO maps, in the order of its format
TPDO1_MAP = ((0x6064, 32), (0x6078, 16), (0x6041, 16))
TPDO2_MAP = ((0x606C, 32),)
RPDO1_MAP = ((0x2030, 16), (0x6040, 16))


def _var(name: str, index: int, sub: int, dtype: int, access: str = "rw",
         default: int | None = None, pdo: bool = False) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type, v.access_type, v.default, v.pdo_mappable = dtype, access, default, pdo
    return v


def _record(name: str, index: int, members: list[tuple[str, int, int, str, int | None]]
            ) -> ODRecord:
    rec = ODRecord(name, index)
    for sub, (mname, dtype, _, access, default) in enumerate(members):
        rec.add_member(_var(mname, index, sub, dtype, access, default))
    return rec


def epos_object_dictionary(node_id: int) -> ObjectDictionary:
    """The EPOS objects this project uses, for the driver's ``RemoteNode`` and the emulator.

    Defaults are those of the rig's exported EPOS configuration (device type 0x00020192,
    vendor 0xFB, product 0x62110000, software 0x2032, 5000/10000 mA current limits, maximum
    speed 5950 rpm, TPDO 1 = position + current + statusword); the PDO communication and
    mapping records are the standard CiA 301 ones (4 + 4, up to 8 entries).

    Parameters
    ----------
    node_id : int
        The drive's CANopen node id (``hardware.epos_node_id``), 1..127.

    Returns
    -------
    canopen.objectdictionary.ObjectDictionary
    """
    od = ObjectDictionary()
    od.node_id = node_id
    od.add_object(_var("Device type", 0x1000, 0, dt.UNSIGNED32, "ro", 0x00020192))
    od.add_object(_var("Error register", 0x1001, 0, dt.UNSIGNED8, "ro", 0))
    od.add_object(_record("Consumer heartbeat time", 0x1016, [
        ("Number of entries", dt.UNSIGNED8, 0, "ro", 2),
        ("Consumer 1 heartbeat time", dt.UNSIGNED32, 0, "rw", 0),
        ("Consumer 2 heartbeat time", dt.UNSIGNED32, 0, "rw", 0)]))
    od.add_object(_var("Producer heartbeat time", 0x1017, 0, dt.UNSIGNED16, "rw", 0))
    od.add_object(_record("Identity", 0x1018, [
        ("Number of entries", dt.UNSIGNED8, 0, "ro", 4),
        ("Vendor ID", dt.UNSIGNED32, 0, "ro", 0x000000FB),
        ("Product code", dt.UNSIGNED32, 0, "ro", 0x62110000),
        ("Revision number", dt.UNSIGNED32, 0, "ro", 0x20320000),
        ("Serial number", dt.UNSIGNED32, 0, "ro", 0)]))
    for n in range(4):
        od.add_object(_record(f"Receive PDO {n + 1} parameter", 0x1400 + n, [
            ("Highest sub-index", dt.UNSIGNED8, 0, "ro", 2),
            ("COB-ID", dt.UNSIGNED32, 0, "rw", 0x80000000 | (0x200 + 0x100 * n + node_id)),
            ("Transmission type", dt.UNSIGNED8, 0, "rw", 255)]))
        od.add_object(_mapping(f"Receive PDO {n + 1} mapping", 0x1600 + n))
        od.add_object(_record(f"Transmit PDO {n + 1} parameter", 0x1800 + n, [
            ("Highest sub-index", dt.UNSIGNED8, 0, "ro", 3),
            ("COB-ID", dt.UNSIGNED32, 0, "rw", 0x80000000 | (0x180 + 0x100 * n + node_id)),
            ("Transmission type", dt.UNSIGNED8, 0, "rw", 255),
            ("Inhibit time", dt.UNSIGNED16, 0, "rw", 0)]))
        od.add_object(_mapping(f"Transmit PDO {n + 1} mapping", 0x1A00 + n))
    od.add_object(_record("Version numbers", 0x2003, [
        ("Number of entries", dt.UNSIGNED8, 0, "ro", 2),
        ("Software version", dt.UNSIGNED16, 0, "ro", 0x2032),
        ("Hardware version", dt.UNSIGNED16, 0, "ro", 0x6211)]))
    od.add_object(_var("Current mode setting value", 0x2030, 0, dt.INTEGER16, "rw", 0, True))
    od.add_object(_var("Controlword", 0x6040, 0, dt.UNSIGNED16, "rw", 0, True))
    od.add_object(_var("Statusword", 0x6041, 0, dt.UNSIGNED16, "ro",
                       STATUSWORD[SWITCH_ON_DISABLED], True))
    od.add_object(_var("Modes of operation", 0x6060, 0, dt.INTEGER8, "rw", 1))
    od.add_object(_var("Modes of operation display", 0x6061, 0, dt.INTEGER8, "ro", 1))
    od.add_object(_var("Position actual value", 0x6064, 0, dt.INTEGER32, "ro", 0, True))
    od.add_object(_var("Velocity actual value", 0x606C, 0, dt.INTEGER32, "ro", 0, True))
    od.add_object(_var("Current actual value", 0x6078, 0, dt.INTEGER16, "ro", 0, True))
    od.add_object(_record("Motor data", 0x6410, [
        ("Number of entries", dt.UNSIGNED8, 0, "ro", 4),
        ("Continuous current limit", dt.UNSIGNED16, 0, "rw", 5000),
        ("Output current limit", dt.UNSIGNED16, 0, "rw", 10000),
        ("Pole pair number", dt.UNSIGNED8, 0, "rw", 1),
        ("Maximal speed in current mode", dt.UNSIGNED32, 0, "rw", 5950)]))
    return od


def _mapping(name: str, index: int) -> ODRecord:
    arr = ODRecord(name, index)
    arr.add_member(_var("Number of mapped objects", index, 0, dt.UNSIGNED8, "rw", 0))
    for sub in range(1, 9):
        arr.add_member(_var(f"Mapped object {sub}", index, sub, dt.UNSIGNED32, "rw", 0))
    return arr
