"""Built-in routines that vrc emulates (shared/PDL2.md §9). Angles in degrees, CLOCK in s.

Each :class:`Builtin` has an arity range, a result type (None for a procedure), the indices of
arguments it writes back (by reference) and the implementation ``fn(env, *values)``. A function
returns its result; a procedure with ``outs`` returns a tuple of the new values of those
arguments. ``env`` gives the clock, the random generator and the arm port.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from vrc.interpreter.ports import MotionRejected
from vrc.interpreter.sysvars import VType
from vrc.interpreter.values import JointPos, PdlPath, Position, Vector

INT_MIN, INT_MAX = -(2**31), 2**31 - 1


class BuiltinError(Exception):
    """Bad argument value; the runtime turns it into a PdlRuntimeError at the call's span."""


class BuiltinUnsupported(BuiltinError):
    """The built-in needs something the ports do not provide (a "not supported in vrc" error)."""


@dataclass(frozen=True, slots=True)
class Builtin:
    min_args: int
    max_args: int
    ret: VType | None
    fn: Callable
    outs: tuple[int, ...] = ()
    arg_types: tuple[VType | None, ...] = ()
    out_only: tuple[int, ...] = ()  # arguments that are written, never read


def _num(v) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise BuiltinError("a number is required")
    return float(v)


def _int(v) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise BuiltinError("an INTEGER is required")
    return v


def _to_int(x: float) -> int:
    if not math.isfinite(x) or not INT_MIN <= x <= INT_MAX:
        raise BuiltinError("result does not fit in an INTEGER")
    return int(x)


def _sqrt(env, x):
    x = _num(x)
    if x < 0:
        raise BuiltinError("SQRT of a negative number")
    return math.sqrt(x)


def _ln(env, x):
    x = _num(x)
    if x <= 0:
        raise BuiltinError("LN of a non-positive number")
    return math.log(x)


def _asin(env, x):
    x = _num(x)
    if abs(x) > 1:
        raise BuiltinError("ASIN argument outside [-1, 1]")
    return math.degrees(math.asin(x))


def _acos(env, x):
    x = _num(x)
    if abs(x) > 1:
        raise BuiltinError("ACOS argument outside [-1, 1]")
    return math.degrees(math.acos(x))


def _round(env, x):
    x = _num(x)
    # PDL2 ROUND: to the nearest integer, halves away from zero.
    return _to_int(math.floor(abs(x) + 0.5) * (1 if x >= 0 else -1))


def _abs(env, x):
    if isinstance(x, int) and not isinstance(x, bool):
        if x == INT_MIN:
            raise BuiltinError("ABS overflows an INTEGER")
        return abs(x)
    return abs(_num(x))


def _bit(v, b) -> int:
    b = _int(b)
    if not 1 <= b <= 32:
        raise BuiltinError(f"bit number {b} outside 1..32")
    return 1 << (b - 1)


def _signed(v: int) -> int:
    v &= 0xFFFFFFFF
    return v - (1 << 32) if v & 0x80000000 else v


def _bit_test(env, v, b, state=True):
    return bool(_int(v) & _bit(v, b)) == bool(state)


def _str(v) -> str:
    if not isinstance(v, str):
        raise BuiltinError("a STRING is required")
    return v


def _str_xtrt(env, s, start, length):
    s, start, length = _str(s), _int(start), _int(length)
    if start < 1 or length < 0:
        raise BuiltinError("STR_XTRT index out of range")
    return s[start - 1 : start - 1 + length]


def _str_loc(env, s, sub):
    return _str(s).find(_str(sub)) + 1


def _str_del(env, s, start, length):
    s, start, length = _str(s), _int(start), _int(length)
    if start < 1 or length < 0:
        raise BuiltinError("STR_DEL index out of range")
    return (s[: start - 1] + s[start - 1 + length :],)


def _str_ins(env, s, sub, start):
    s, sub, start = _str(s), _str(sub), _int(start)
    if not 1 <= start <= len(s) + 1:
        raise BuiltinError("STR_INS index out of range")
    return (s[: start - 1] + sub + s[start - 1 :],)


def _chr(env, code):
    code = _int(code)
    if not 0 <= code <= 255:
        raise BuiltinError(f"CHR code {code} outside 0..255")
    return chr(code)


def _ord(env, s, i=1):
    s, i = _str(s), _int(i)
    if not 1 <= i <= len(s):
        raise BuiltinError("ORD index out of range")
    return ord(s[i - 1])


def _pos(env, x=0.0, y=0.0, z=0.0, a=0.0, e=0.0, r=0.0, cnfg=""):
    return Position(_num(x), _num(y), _num(z), _num(a), _num(e), _num(r), _str(cnfg))


def _vec(env, x, y, z):
    return Vector(_num(x), _num(y), _num(z))


def _jnt(env, *vals):
    # JNT(jp, j1, ..., jn) in PDL2 sets a JOINTPOS: here a function returning the new value.
    return (JointPos(tuple(_num(v) for v in vals)),)


def _pos_shift(env, p, v):
    if not isinstance(p, Position) or not isinstance(v, Vector):
        raise BuiltinError("POS_SHIFT needs a POSITION and a VECTOR")
    return (Position(p.x + v.x, p.y + v.y, p.z + v.z, p.a, p.e, p.r, p.cnfg),)


def _pos_inv(env, p):
    if not isinstance(p, Position):
        raise BuiltinError("POS_INV needs a POSITION")
    import numpy as np

    return Position.from_matrix(np.linalg.inv(p.matrix()), p.cnfg)


def _pos_get_loc(env, p):
    return Vector(p.x, p.y, p.z)


def _arm_pos(env, arm=1, *_):
    return env.arm.current_position(_int(arm))


def _arm_jntp(env, arm=1):
    return env.arm.current_joints(_int(arm))


def _kinematics(env, method: str):
    fn = getattr(env.arm, method, None)
    if fn is None:
        raise BuiltinUnsupported(f"the arm port provides no {method}()")
    return fn


def _frames(env, tool, uframe) -> tuple[Position, Position]:
    tool = env.sysvars["$TOOL"] if tool is None else tool
    uframe = env.sysvars["$UFRAME"] if uframe is None else uframe
    if not isinstance(tool, Position) or not isinstance(uframe, Position):
        raise BuiltinError("tool and frame must be POSITIONs")
    return tool, uframe


def _pos_to_jntp(env, pos, _jntp=None, arm=None, *_rest):
    # POS_TO_JNTP(pos, jntp_var <, arm>): inverse kinematics with $TOOL and $UFRAME in force
    # (PDL2 manual, unverified; extra arguments such as a weight are accepted and ignored).
    if not isinstance(pos, Position):
        raise BuiltinError("a POSITION is required")
    arm = env.sysvars["$PROG_ARM"] if arm is None else _int(arm)
    tool, uframe = _frames(env, None, None)
    try:
        jnt = _kinematics(env, "ik")(pos, arm, tool, uframe)
    except MotionRejected as exc:
        raise BuiltinError(f"unreachable position: {exc.reason}") from None
    return (jnt,)


def _jntp_to_pos(env, jnt, _pos=None, tool=None, uframe=None):
    # JNTP_TO_POS(jntp, pos_var <, tool> <, uframe>): forward kinematics (PDL2 manual,
    # unverified); without tool / uframe the $TOOL and $UFRAME in force.
    if not isinstance(jnt, JointPos):
        raise BuiltinError("a JOINTPOS is required")
    tool, uframe = _frames(env, tool, uframe)
    return (_kinematics(env, "fk")(jnt, jnt.arm, tool, uframe),)


def _pos_xtrt(env, pos, *_outs):
    # POS_XTRT(pos, x, y, z, e1, e2, e3 <, cnfg>): the fields into variables (mm, degrees).
    if not isinstance(pos, Position):
        raise BuiltinError("a POSITION is required")
    return (pos.x, pos.y, pos.z, pos.a, pos.e, pos.r, pos.cnfg)


def _random(env, n=None):
    # RANDOM: a REAL in [0, 1), or an INTEGER in 0..n-1; seeded per run for reproducibility.
    return env.rng.random() if n is None else env.rng.randrange(max(_int(n), 1))


# ------------------------------------------------------------------------------ paths


def _path(p) -> PdlPath:
    if not isinstance(p, PdlPath):
        raise BuiltinError("a PATH is required")
    return p


def _node_app(env, p, n=1):
    # NODE_APP(path <, n>): n uninitialized nodes appended at the end
    p = _path(p).copy()
    for _ in range(_int(n)):
        p.nodes.append(p.new_node())
    return (p,)


def _node_del(env, p, first, n=1):
    # NODE_DEL(path, first <, n>): n nodes deleted from node ``first`` on
    p, first, n = _path(p).copy(), _int(first), _int(n)
    if not 1 <= first <= len(p.nodes) or n < 0 or first + n - 1 > len(p.nodes):
        raise BuiltinError(f"nodes {first}..{first + n - 1} are not in the PATH "
                           f"(1..{len(p.nodes)})")
    del p.nodes[first - 1:first - 1 + n]
    return (p,)


def _node_ins(env, p, pos, n=1):
    # NODE_INS(path, pos <, n>): n uninitialized nodes inserted before node ``pos``
    p, pos = _path(p).copy(), _int(pos)
    if not 1 <= pos <= len(p.nodes) + 1:
        raise BuiltinError(f"node {pos} is not in the PATH (1..{len(p.nodes) + 1})")
    for _ in range(_int(n)):
        p.nodes.insert(pos - 1, p.new_node())
    return (p,)


# ------------------------------------------------------------------------------ arm data


def _pos_in_range(env, target, *_outs):
    # POS_IN_RANGE(jntp_or_pos, flag_var): TRUE when the joints are within the stroke ends
    # (a POSITION: when it is reachable by inverse kinematics within them)
    data = getattr(env.arm, "arm_data", None)
    if data is None:
        raise BuiltinUnsupported("the arm port gives no arm data")
    if isinstance(target, Position):
        try:
            target = _kinematics(env, "ik")(target, env.sysvars["$PROG_ARM"],
                                            *_frames(env, None, None))
        except MotionRejected:
            return (False,)
    if not isinstance(target, JointPos):
        raise BuiltinError("a JOINTPOS or POSITION is required")
    d = data(target.arm or 1)
    vals = target.values[: d.dof]
    ok = len(vals) == d.dof and all(lo <= v <= hi for v, lo, hi in zip(vals, d.lower, d.upper,
                                                                       strict=True))
    return (ok,)


def _rpy_of(p: Position) -> tuple[float, float, float]:
    import numpy as np

    r = p.matrix()[:3, :3]
    # R = Rz(yaw) Ry(pitch) Rx(roll)
    pitch = math.degrees(math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0])))
    if math.hypot(r[0, 0], r[1, 0]) < 1e-12:  # gimbal lock: roll carries it all
        return math.degrees(math.atan2(-r[1, 2], r[1, 1])), pitch, 0.0
    del np
    return (math.degrees(math.atan2(r[2, 1], r[2, 2])), pitch,
            math.degrees(math.atan2(r[1, 0], r[0, 0])))


def _pos_get_rpy(env, p, *_outs):
    # POS_GET_RPY(pos, roll, pitch, yaw): orientation as roll (X), pitch (Y), yaw (Z), degrees,
    # R = Rz(yaw)·Ry(pitch)·Rx(roll)
    if not isinstance(p, Position):
        raise BuiltinError("a POSITION is required")
    return _rpy_of(p)


def _pos_set_rpy(env, p, roll, pitch, yaw):
    # POS_SET_RPY(pos, roll, pitch, yaw): the orientation of pos set from roll, pitch, yaw
    import numpy as np

    if not isinstance(p, Position):
        raise BuiltinError("a POSITION is required")
    r, pt, y = (math.radians(_num(v)) for v in (roll, pitch, yaw))
    cx, sx, cy, sy, cz, sz = math.cos(r), math.sin(r), math.cos(pt), math.sin(pt), \
        math.cos(y), math.sin(y)
    rot = np.array([[cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                    [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                    [-sy, cy * sx, cy * cx]])
    m = p.matrix()
    m[:3, :3] = rot
    q = Position.from_matrix(m, p.cnfg)
    return (Position(p.x, p.y, p.z, q.a, q.e, q.r, p.cnfg),)


def _err_str(env, number, flags=0, *_outs):
    # ERR_STR(number <, flags> <, severity_var>): a text for the error number; the severity
    # written back is 4 (error) for program errors (vrc has no error-text database)
    return (f"error {_int(number)}", 4)


def _sensor_trk(env, on, arm=1, *_):
    # SENSOR_TRK(on <, arm>): sensor tracking mode on or off. vrc accepts it (the arm follows
    # its programmed path: $SENSOR_TYPE 0 = suspended); sensor corrections are not emulated.
    if not isinstance(on, bool):
        raise BuiltinError("SENSOR_TRK needs a BOOLEAN")


_R, _I, _B, _S, _P = VType.REAL, VType.INTEGER, VType.BOOLEAN, VType.STRING, VType.POSITION

BUILTINS: dict[str, Builtin] = {
    "SIN": Builtin(1, 1, _R, lambda env, x: math.sin(math.radians(_num(x)))),
    "COS": Builtin(1, 1, _R, lambda env, x: math.cos(math.radians(_num(x)))),
    "TAN": Builtin(1, 1, _R, lambda env, x: math.tan(math.radians(_num(x)))),
    "ASIN": Builtin(1, 1, _R, _asin),
    "ACOS": Builtin(1, 1, _R, _acos),
    "ATAN2": Builtin(2, 2, _R, lambda env, y, x: math.degrees(math.atan2(_num(y), _num(x)))),
    "SQRT": Builtin(1, 1, _R, _sqrt),
    "ABS": Builtin(1, 1, None, _abs),  # result type follows the argument
    "EXP": Builtin(1, 1, _R, lambda env, x: math.exp(min(_num(x), 700.0))),
    "LN": Builtin(1, 1, _R, _ln),
    "ROUND": Builtin(1, 1, _I, _round),
    "TRUNC": Builtin(1, 1, _I, lambda env, x: _to_int(math.trunc(_num(x)))),
    "RANDOM": Builtin(0, 1, None, _random),
    "STR_LEN": Builtin(1, 1, _I, lambda env, s: len(_str(s))),
    "STR_CAT": Builtin(2, 2, _S, lambda env, a, b: _str(a) + _str(b)),
    "STR_LOC": Builtin(2, 2, _I, _str_loc),
    # STR_XTRT(s, start, len) as a function, or STR_XTRT(s, start, len, dest) as a procedure
    "STR_XTRT": Builtin(3, 4, _S, lambda env, s, a, n, *_: (_str_xtrt(env, s, a, n),) * 2,
                        outs=(3,), out_only=(3,)),
    "STR_DEL": Builtin(3, 3, None, _str_del, outs=(0,)),
    "STR_INS": Builtin(3, 3, None, _str_ins, outs=(0,)),
    "CHR": Builtin(1, 1, _S, _chr),
    "ORD": Builtin(1, 2, _I, _ord),
    "BIT_TEST": Builtin(2, 3, _B, _bit_test),
    "BIT_SET": Builtin(2, 2, None, lambda env, v, b: (_signed(_int(v) | _bit(v, b)),), outs=(0,)),
    "BIT_CLEAR": Builtin(2, 2, None, lambda env, v, b: (_signed(_int(v) & ~_bit(v, b)),),
                         outs=(0,)),
    "BIT_FLIP": Builtin(2, 2, None, lambda env, v, b: (_signed(_int(v) ^ _bit(v, b)),), outs=(0,)),
    "CLOCK": Builtin(0, 0, _I, lambda env: int(env.now)),
    "POS": Builtin(0, 7, _P, _pos),
    "VEC": Builtin(3, 3, VType.VECTOR, _vec),
    "JNT": Builtin(1, 11, None, lambda env, jp, *v: _jnt(env, *v), outs=(0,), out_only=(0,)),
    "POS_SHIFT": Builtin(2, 2, None, _pos_shift, outs=(0,)),
    "POS_INV": Builtin(1, 1, _P, _pos_inv),
    "POS_GET_LOC": Builtin(1, 1, VType.VECTOR, _pos_get_loc),
    "ARM_POS": Builtin(0, 4, _P, _arm_pos),
    "ARM_JNTP": Builtin(0, 1, VType.JOINTPOS, _arm_jntp),
    "POS_TO_JNTP": Builtin(2, 4, None, _pos_to_jntp, outs=(1,), out_only=(1,)),
    "JNTP_TO_POS": Builtin(2, 4, None, _jntp_to_pos, outs=(1,), out_only=(1,)),
    "NODE_APP": Builtin(1, 2, None, _node_app, outs=(0,)),
    "NODE_DEL": Builtin(2, 3, None, _node_del, outs=(0,)),
    "NODE_INS": Builtin(2, 3, None, _node_ins, outs=(0,)),
    "PATH_LEN": Builtin(1, 1, _I, lambda env, p: len(_path(p).nodes)),
    "POS_IN_RANGE": Builtin(2, 2, None, _pos_in_range, outs=(1,), out_only=(1,)),
    "POS_GET_RPY": Builtin(4, 4, None, _pos_get_rpy, outs=(1, 2, 3), out_only=(1, 2, 3)),
    "POS_SET_RPY": Builtin(4, 4, None, _pos_set_rpy, outs=(0,)),
    "ERR_STR": Builtin(1, 3, _S, _err_str, outs=(2,), out_only=(2,)),
    "SENSOR_TRK": Builtin(1, 3, None, _sensor_trk),
    "POS_XTRT": Builtin(7, 8, None, _pos_xtrt, outs=(1, 2, 3, 4, 5, 6, 7),
                        out_only=(1, 2, 3, 4, 5, 6, 7)),
}
# VAR_UNINIT is compiled specially (its argument must not be read).
SPECIAL = frozenset({"VAR_UNINIT"})
