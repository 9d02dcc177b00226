"""CiA 301 / CiA 402 profile definitions shared by the emulated drives and the master.

Object indices, enumerations of states, commands, modes and codes (never bare hex elsewhere),
COB-ID helpers and the pure power state machine (CANOPEN.md §1.2-§1.3).
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

# ---------------------------------------------------------------------------------------------
# Object indices


class Obj(IntEnum):
    """Object dictionary indices used by the servo drive (CANOPEN.md §1.1)."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    ERROR_HISTORY = 0x1003
    COB_ID_SYNC = 0x1005
    COMM_CYCLE_PERIOD = 0x1006
    SYNC_WINDOW = 0x1007
    DEVICE_NAME = 0x1008
    COB_ID_EMCY = 0x1014
    CONSUMER_HEARTBEAT = 0x1016
    PRODUCER_HEARTBEAT = 0x1017
    IDENTITY = 0x1018
    SYNC_COUNTER_OVERFLOW = 0x1019
    SDO_SERVER = 0x1200
    RPDO_COMM = 0x1400
    RPDO_MAP = 0x1600
    TPDO_COMM = 0x1800
    TPDO_MAP = 0x1A00
    ERROR_CODE = 0x603F
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    QUICK_STOP_OPTION = 0x605A
    SHUTDOWN_OPTION = 0x605B
    DISABLE_OPERATION_OPTION = 0x605C
    HALT_OPTION = 0x605D
    FAULT_REACTION_OPTION = 0x605E
    MODES_OF_OPERATION = 0x6060
    MODES_OF_OPERATION_DISPLAY = 0x6061
    POSITION_DEMAND = 0x6062
    POSITION_INTERNAL = 0x6063
    POSITION_ACTUAL = 0x6064
    FOLLOWING_ERROR_WINDOW = 0x6065
    FOLLOWING_ERROR_TIMEOUT = 0x6066
    POSITION_WINDOW = 0x6067
    POSITION_WINDOW_TIME = 0x6068
    VELOCITY_ACTUAL = 0x606C
    TARGET_TORQUE = 0x6071
    MAX_TORQUE = 0x6072
    MAX_CURRENT = 0x6073
    TORQUE_DEMAND = 0x6074
    MOTOR_RATED_CURRENT = 0x6075
    MOTOR_RATED_TORQUE = 0x6076
    TORQUE_ACTUAL = 0x6077
    TARGET_POSITION = 0x607A
    SOFTWARE_POSITION_LIMIT = 0x607D
    MAX_MOTOR_SPEED = 0x6080
    QUICK_STOP_DECELERATION = 0x6085
    ENCODER_RESOLUTION = 0x608F
    GEAR_RATIO = 0x6091
    HOMING_METHOD = 0x6098
    HOMING_SPEEDS = 0x6099
    HOMING_ACCELERATION = 0x609A
    POSITION_OFFSET = 0x60B0
    VELOCITY_OFFSET = 0x60B1
    TORQUE_OFFSET = 0x60B2
    INTERPOLATION_PERIOD = 0x60C2
    POSITIVE_TORQUE_LIMIT = 0x60E0
    NEGATIVE_TORQUE_LIMIT = 0x60E1
    FOLLOWING_ERROR_ACTUAL = 0x60F4
    TARGET_VELOCITY = 0x60FF
    SUPPORTED_DRIVE_MODES = 0x6502


# ---------------------------------------------------------------------------------------------
# NMT


class NmtState(IntEnum):
    """NMT state as carried in the heartbeat byte."""

    BOOTUP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class NmtCommand(IntEnum):
    """NMT command specifiers (frame 0x000, data [cmd, node])."""

    START = 0x01
    STOP = 0x02
    ENTER_PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


COB_NMT = 0x000
COB_SYNC = 0x080


def cob_emcy(node: int) -> int:
    """EMCY COB-ID of ``node``."""
    return 0x080 + node


def cob_tpdo(k: int, node: int) -> int:
    """Default COB-ID of TPDO ``k`` (1..4) of ``node``."""
    return 0x080 + 0x100 * k + node


def cob_rpdo(k: int, node: int) -> int:
    """Default COB-ID of RPDO ``k`` (1..4) of ``node``."""
    return 0x100 + 0x100 * k + node


def cob_sdo_tx(node: int) -> int:
    """SDO server → client COB-ID."""
    return 0x580 + node


def cob_sdo_rx(node: int) -> int:
    """SDO client → server COB-ID."""
    return 0x600 + node


def cob_heartbeat(node: int) -> int:
    """Heartbeat / boot-up COB-ID."""
    return 0x700 + node


PDO_NOT_VALID = 1 << 31
PDO_RTR_NOT_ALLOWED = 1 << 30


# ---------------------------------------------------------------------------------------------
# SDO


class SdoAbortCode(IntEnum):
    """SDO abort codes (CiA 301)."""

    TOGGLE_BIT = 0x05030000
    TIMEOUT = 0x05040000
    BAD_COMMAND = 0x05040001
    OUT_OF_MEMORY = 0x05040005
    UNSUPPORTED_ACCESS = 0x06010000
    WRITE_ONLY = 0x06010001
    READ_ONLY = 0x06010002
    NO_OBJECT = 0x06020000
    NOT_MAPPABLE = 0x06040041
    PDO_LENGTH_EXCEEDED = 0x06040042
    INCOMPATIBLE_PARAMETER = 0x06040043
    INCOMPATIBLE_DEVICE = 0x06040047
    HARDWARE = 0x06060000
    LENGTH_MISMATCH = 0x06070010
    LENGTH_TOO_HIGH = 0x06070012
    LENGTH_TOO_LOW = 0x06070013
    NO_SUBINDEX = 0x06090011
    VALUE_RANGE = 0x06090030
    VALUE_TOO_HIGH = 0x06090031
    VALUE_TOO_LOW = 0x06090032
    RESOURCE_NOT_AVAILABLE = 0x060A0023
    GENERAL = 0x08000000
    CANNOT_STORE = 0x08000020
    CANNOT_STORE_LOCAL = 0x08000021
    CANNOT_STORE_STATE = 0x08000022
    NO_DATA = 0x08000024


# ---------------------------------------------------------------------------------------------
# EMCY


class EmcyCode(IntEnum):
    """Emergency error codes used by the emulated drive (CANOPEN.md §1.5)."""

    ERROR_RESET = 0x0000
    GENERIC = 0x1000
    CONTINUOUS_OVER_CURRENT = 0x2310
    SHORT_CIRCUIT = 0x2320
    DC_LINK_OVER_VOLTAGE = 0x3210
    DC_LINK_UNDER_VOLTAGE = 0x3220
    DEVICE_TEMPERATURE = 0x4210
    MOTOR_TEMPERATURE = 0x4310
    POSITION_SENSOR = 0x7300
    SYNC_LOST = 0x8100  # communication: SYNC overdue (CANopenNode CO_EMC_COMMUNICATION)
    HEARTBEAT = 0x8130
    PDO_LENGTH = 0x8210  # RPDO shorter than its mapping: not processed
    PDO_LENGTH_EXCEEDED = 0x8220  # RPDO longer than its mapping: processed
    RPDO_TIMEOUT = 0x8250
    FOLLOWING_ERROR = 0x8611
    REFERENCE_LIMIT = 0x8612


class ErrorRegister(IntFlag):
    """Bits of 0x1001."""

    NONE = 0
    GENERIC = 0x01
    CURRENT = 0x02
    VOLTAGE = 0x04
    TEMPERATURE = 0x08
    COMMUNICATION = 0x10
    PROFILE = 0x20
    MANUFACTURER = 0x80


def error_register_for(code: int) -> ErrorRegister:
    """Error register bits set by an EMCY ``code`` (generic bit always set for a fault)."""
    cls = code >> 12
    reg = ErrorRegister.GENERIC
    if cls == 0x2:
        reg |= ErrorRegister.CURRENT
    elif cls == 0x3:
        reg |= ErrorRegister.VOLTAGE
    elif cls == 0x4:
        reg |= ErrorRegister.TEMPERATURE
    elif (code >> 8) in (0x81, 0x82):
        reg |= ErrorRegister.COMMUNICATION
    elif cls in (0x7, 0x8):
        reg |= ErrorRegister.PROFILE
    return reg


# ---------------------------------------------------------------------------------------------
# CiA 402 power state machine


class OpMode(IntEnum):
    """Modes of operation (0x6060 / 0x6061)."""

    NONE = 0
    PROFILE_POSITION = 1
    VELOCITY = 2
    PROFILE_VELOCITY = 3
    PROFILE_TORQUE = 4
    HOMING = 6
    INTERPOLATED_POSITION = 7
    CSP = 8
    CSV = 9
    CST = 10


def supported_modes_bits(modes: tuple[OpMode, ...]) -> int:
    """0x6502 bit pattern for ``modes`` (bit = mode − 1)."""
    bits = 0
    for m in modes:
        bits |= 1 << (int(m) - 1)
    return bits


class State402(IntEnum):
    """Power states of the drive."""

    NOT_READY_TO_SWITCH_ON = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


class CW(IntFlag):
    """Controlword 0x6040 bits."""

    SWITCH_ON = 0x0001
    ENABLE_VOLTAGE = 0x0002
    QUICK_STOP = 0x0004  # active low
    ENABLE_OPERATION = 0x0008
    FAULT_RESET = 0x0080
    HALT = 0x0100


class Controlword(IntEnum):
    """Typical controlword values of the device-control commands."""

    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    DISABLE_OPERATION = 0x0007
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080


class SW(IntFlag):
    """Statusword 0x6041 bits."""

    READY_TO_SWITCH_ON = 0x0001
    SWITCHED_ON = 0x0002
    OPERATION_ENABLED = 0x0004
    FAULT = 0x0008
    VOLTAGE_ENABLED = 0x0010
    QUICK_STOP = 0x0020  # active low
    SWITCH_ON_DISABLED = 0x0040
    WARNING = 0x0080
    REMOTE = 0x0200
    TARGET_REACHED = 0x0400
    INTERNAL_LIMIT = 0x0800
    FOLLOWS_COMMAND = 0x1000  # cyclic modes: drive follows the command value
    FOLLOWING_ERROR = 0x2000  # CSP


# The state bits of the statusword for each state (bits 0-6; CANOPEN.md §1.3 example values).
STATE_BITS: dict[State402, int] = {
    State402.NOT_READY_TO_SWITCH_ON: 0x0000,
    State402.SWITCH_ON_DISABLED: 0x0040,
    State402.READY_TO_SWITCH_ON: 0x0031,
    State402.SWITCHED_ON: 0x0033,
    State402.OPERATION_ENABLED: 0x0037,
    State402.QUICK_STOP_ACTIVE: 0x0017,
    State402.FAULT_REACTION_ACTIVE: 0x001F,
    State402.FAULT: 0x0008,
}

_DECODE = (
    (0x004F, 0x0000, State402.NOT_READY_TO_SWITCH_ON),
    (0x004F, 0x0040, State402.SWITCH_ON_DISABLED),
    (0x006F, 0x0021, State402.READY_TO_SWITCH_ON),
    (0x006F, 0x0023, State402.SWITCHED_ON),
    (0x006F, 0x0027, State402.OPERATION_ENABLED),
    (0x006F, 0x0007, State402.QUICK_STOP_ACTIVE),
    (0x004F, 0x000F, State402.FAULT_REACTION_ACTIVE),
    (0x004F, 0x0008, State402.FAULT),
)


def decode_state(statusword: int) -> State402 | None:
    """The power state encoded in ``statusword`` (None if the bits match no state)."""
    for mask, value, state in _DECODE:
        if statusword & mask == value:
            return state
    return None


class Command(IntEnum):
    """Device-control commands decoded from a controlword (context decides 'switch on' vs
    'disable operation', which share a bit pattern)."""

    NONE = 0
    SHUTDOWN = 1
    SWITCH_ON = 2  # also "disable operation" in OPERATION ENABLED
    ENABLE_OPERATION = 3
    DISABLE_VOLTAGE = 4
    QUICK_STOP = 5
    FAULT_RESET = 6


def decode_command(cw: int, previous_cw: int) -> Command:
    """Decode the device-control command of controlword ``cw`` (bit 7 edge needs the previous)."""
    # plain int masks: IntFlag operators cost ~1 µs each on this per-SYNC path
    if cw & 0x0080 and not previous_cw & 0x0080:
        return Command.FAULT_RESET
    if cw & 0x0082 == 0x0000:
        return Command.DISABLE_VOLTAGE
    if cw & 0x0086 == 0x0002:
        return Command.QUICK_STOP
    if cw & 0x0087 == 0x0006:
        return Command.SHUTDOWN
    if cw & 0x008F == 0x0007:
        return Command.SWITCH_ON
    if cw & 0x008F == 0x000F:
        return Command.ENABLE_OPERATION
    return Command.NONE


S = State402
C = Command
# (state, command) -> (next state, transition number). Quick-stop-active → OE (16) is only
# allowed when 0x605A is 5..8; the drive checks that itself.
TRANSITIONS: dict[tuple[State402, Command], tuple[State402, int]] = {
    (S.SWITCH_ON_DISABLED, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, 2),
    (S.READY_TO_SWITCH_ON, C.SWITCH_ON): (S.SWITCHED_ON, 3),
    (S.READY_TO_SWITCH_ON, C.ENABLE_OPERATION): (S.OPERATION_ENABLED, 34),  # 3 + 4 at once
    (S.READY_TO_SWITCH_ON, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, 7),
    (S.READY_TO_SWITCH_ON, C.QUICK_STOP): (S.SWITCH_ON_DISABLED, 7),
    (S.SWITCHED_ON, C.ENABLE_OPERATION): (S.OPERATION_ENABLED, 4),
    (S.SWITCHED_ON, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, 6),
    (S.SWITCHED_ON, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, 10),
    (S.SWITCHED_ON, C.QUICK_STOP): (S.SWITCH_ON_DISABLED, 10),
    (S.OPERATION_ENABLED, C.SWITCH_ON): (S.SWITCHED_ON, 5),
    (S.OPERATION_ENABLED, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, 8),
    (S.OPERATION_ENABLED, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, 9),
    (S.OPERATION_ENABLED, C.QUICK_STOP): (S.QUICK_STOP_ACTIVE, 11),
    (S.QUICK_STOP_ACTIVE, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, 12),
    (S.QUICK_STOP_ACTIVE, C.ENABLE_OPERATION): (S.OPERATION_ENABLED, 16),
    (S.FAULT, C.FAULT_RESET): (S.SWITCH_ON_DISABLED, 15),
}
del S, C

# States in which the power stage produces torque (the holding brake is open).
POWERED_STATES = frozenset(
    {State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE, State402.FAULT_REACTION_ACTIVE}
)
