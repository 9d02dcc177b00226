"""The PDL2 abstract syntax tree: frozen dataclasses, each with its source :class:`Span`.

Names are kept as written; the checker and compiler compare them case-insensitively (upper).
Built by :mod:`interpreter.parser`; read by the checker and the compiler, never mutated.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from vrc.interpreter.errors import Span

# ------------------------------------------------------------------ expressions


@dataclass(frozen=True, slots=True)
class IntLit:
    value: int
    span: Span


@dataclass(frozen=True, slots=True)
class RealLit:
    value: float
    span: Span


@dataclass(frozen=True, slots=True)
class StrLit:
    value: str
    span: Span


@dataclass(frozen=True, slots=True)
class Name:
    """A plain identifier: variable, constant, predefined constant or parameterless function."""

    name: str
    span: Span


@dataclass(frozen=True, slots=True)
class SysVar:
    """A ``$`` system variable."""

    name: str
    span: Span


@dataclass(frozen=True, slots=True)
class Index:
    base: Expr
    indices: tuple[Expr, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Field:
    base: Expr
    name: str
    span: Span


@dataclass(frozen=True, slots=True)
class Call:
    """A function call in an expression (or a call statement's target)."""

    name: str
    args: tuple[Expr, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Paren:
    """A parenthesised expression; as a call argument it means pass-by-value."""

    expr: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Unary:
    op: str  # 'NOT', '-', '+'
    operand: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Binary:
    op: str  # upper-case operator: '+', 'AND', '<>', ...
    left: Expr
    right: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Edge:
    """A port edge ``$DIN[n]+`` (rising) or ``$DIN[n]-`` (falling); only in WHEN."""

    target: Expr
    rising: bool
    span: Span


@dataclass(frozen=True, slots=True)
class JntLit:
    """A joint-position literal ``{j1, ..., jn}`` (degrees)."""

    items: tuple[Expr, ...]
    span: Span


class EventType(StrEnum):
    """Events that only a WHEN condition can test (besides port edges and motion events)."""

    ERRORCLASS = "ERRORCLASS"  # an error of a class (EC_PROG, ...) occurred [BY prog]
    ERRORNUM = "ERRORNUM"  # error number n occurred [BY prog]
    EVENT = "EVENT"  # user event n was signalled (SIGNAL EVENT n) [BY prog | ANY]
    HOLD = "HOLD"  # the HOLD button / statement [BY prog]
    SEGMENT_WAIT = "SEGMENT WAIT"  # a MOVE ALONG path waits at a node with $SEG_WAIT


@dataclass(frozen=True, slots=True)
class Event:
    """``ERRORCLASS c``, ``ERRORNUM n``, ``EVENT n``, ``HOLD`` (each ``[BY prog, ...]``) or
    ``SEGMENT WAIT path``: an event term of a WHEN condition, combinable with AND / OR like
    a port edge. ``arg`` is the number (ERRORNUM, EVENT) or the path (SEGMENT WAIT); ``name``
    the error class; ``by`` the program names as written (``ANY`` kept as a name)."""

    kind: EventType
    arg: Expr | None
    name: str | None
    by: tuple[str, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class OpenDim:
    """``*`` as an array bound: ``ARRAY[*] OF REAL``, an open-array routine parameter."""

    span: Span


Expr = IntLit | RealLit | StrLit | Name | SysVar | Index | Field | Call | Paren | Unary | Binary
Expr = Expr | Edge | JntLit | Event

# ------------------------------------------------------------------ types


@dataclass(frozen=True, slots=True)
class SimpleType:
    """``INTEGER``, ``STRING[n]``, ``JOINTPOS FOR ARM[n]``, a user type name, ..."""

    name: str
    size: Expr | None
    arm: Expr | None
    span: Span


@dataclass(frozen=True, slots=True)
class ArrayType:
    dims: tuple[Expr | OpenDim, ...]  # OpenDim only in routine parameters
    elem: TypeRef
    span: Span


@dataclass(frozen=True, slots=True)
class PathType:
    node: str
    span: Span


TypeRef = SimpleType | ArrayType | PathType

# ------------------------------------------------------------------ statements


@dataclass(frozen=True, slots=True)
class Assign:
    target: Expr
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class CallStmt:
    name: str
    args: tuple[Expr, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class If:
    cond: Expr
    then: tuple[Stmt, ...]
    orelse: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Case:
    values: tuple[Expr, ...]
    body: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Select:
    expr: Expr
    cases: tuple[Case, ...]
    orelse: tuple[Stmt, ...] | None
    span: Span


@dataclass(frozen=True, slots=True)
class For:
    var: str
    var_span: Span
    start: Expr
    stop: Expr
    down: bool
    body: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class While:
    cond: Expr
    body: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Repeat:
    body: tuple[Stmt, ...]
    cond: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Goto:
    label: str
    span: Span


@dataclass(frozen=True, slots=True)
class Label:
    name: str
    span: Span


@dataclass(frozen=True, slots=True)
class Return:
    value: Expr | None
    span: Span


@dataclass(frozen=True, slots=True)
class ExitCycle:
    span: Span


@dataclass(frozen=True, slots=True)
class CycleMark:
    """``CYCLE`` standing after the initial statements of the main body."""

    span: Span


@dataclass(frozen=True, slots=True)
class Delay:
    ms: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class WaitFor:
    cond: Expr
    span: Span


class SemOp(StrEnum):
    WAIT = "WAIT"
    SIGNAL = "SIGNAL"
    CANCEL = "CANCEL"


@dataclass(frozen=True, slots=True)
class SemStmt:
    op: SemOp
    sem: Expr
    span: Span


class SignalKind(StrEnum):
    EVENT = "EVENT"
    SEGMENT = "SEGMENT"


@dataclass(frozen=True, slots=True)
class SignalStmt:
    """``SIGNAL EVENT n`` (raises user event n for WHEN EVENT n) or ``SIGNAL SEGMENT path``
    (lets a MOVE ALONG waiting at a node with ``$SEG_WAIT`` go on)."""

    kind: SignalKind
    arg: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class WriteItem:
    expr: Expr
    width: Expr | None
    prec: Expr | None
    span: Span


@dataclass(frozen=True, slots=True)
class Write:
    lun: Expr
    items: tuple[WriteItem, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Read:
    lun: Expr
    items: tuple[WriteItem, ...]
    span: Span


class HandOp(StrEnum):
    OPEN = "OPEN"
    CLOSE = "CLOSE"
    RELAX = "RELAX"


@dataclass(frozen=True, slots=True)
class Hand:
    op: HandOp
    hand: Expr
    arm: Expr | None
    span: Span


class MoveKind(StrEnum):
    TO = "TO"
    AWAY = "AWAY"
    NEAR = "NEAR"
    RELATIVE = "RELATIVE"
    ABOUT = "ABOUT"  # MOVE ABOUT vec BY angle IN TOOL|UFRAME|BASE: rotate the tool about vec
    ALONG = "ALONG"


@dataclass(frozen=True, slots=True)
class WithAssign:
    """``WITH $X = v``: a motion variable for this move only."""

    target: Expr
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class WithCond:
    """``WITH CONDITION[n]``."""

    number: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Move:
    fly: bool
    arm: Expr | None
    kind: MoveKind
    interp: str | None  # 'JOINT' | 'LINEAR' | 'CIRCULAR' | None ($MOVE_TYPE decides)
    target: Expr
    via: Expr | None
    by: Expr | None  # NEAR ... BY d (mm); ABOUT ... BY angle (degrees)
    frame: str | None  # RELATIVE / ABOUT ... IN TOOL|UFRAME|BASE
    path_range: tuple[Expr, Expr | None] | None
    advance: bool
    withs: tuple[WithAssign | WithCond, ...]
    span: Span


class EventKind(StrEnum):
    BOOL = "BOOL"
    AT_START = "AT START"
    AT_END = "AT END"
    AT_VIA = "AT VIA"  # the motion passes its VIA point (CIRCULAR) or a path node
    TIME_AFTER_START = "TIME AFTER START"
    TIME_BEFORE_END = "TIME BEFORE END"
    DISTANCE_AFTER_START = "DISTANCE AFTER START"
    DISTANCE_BEFORE_END = "DISTANCE BEFORE END"
    OTHER = "OTHER"  # no longer produced by the parser: those events are Event expressions


@dataclass(frozen=True, slots=True)
class When:
    kind: EventKind
    expr: Expr | None  # the boolean, or the time (ms) / distance (mm)
    actions: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class ConditionDef:
    number: Expr
    nodisable: bool
    whens: tuple[When, ...]
    span: Span


class CondOp(StrEnum):
    ENABLE = "ENABLE"
    DISABLE = "DISABLE"
    PURGE = "PURGE"


@dataclass(frozen=True, slots=True)
class CondStmt:
    op: CondOp
    numbers: tuple[Expr, ...]
    span: Span


class ArmOp(StrEnum):
    CANCEL_ALL = "CANCEL ALL"
    CANCEL_CURRENT = "CANCEL CURRENT"
    LOCK = "LOCK"
    UNLOCK = "UNLOCK"
    RESUME = "RESUME"
    HOLD = "HOLD"
    DETACH = "DETACH"
    ATTACH = "ATTACH"


@dataclass(frozen=True, slots=True)
class ArmStmt:
    op: ArmOp
    arms: tuple[Expr, ...]
    span: Span
    all_arms: bool = False  # CANCEL ALL FOR ALL


class ProgOp(StrEnum):
    ACTIVATE = "ACTIVATE"
    DEACTIVATE = "DEACTIVATE"
    PAUSE = "PAUSE"
    UNPAUSE = "UNPAUSE"


@dataclass(frozen=True, slots=True)
class ProgStmt:
    op: ProgOp
    progs: tuple[str, ...]  # empty: this program
    span: Span


@dataclass(frozen=True, slots=True)
class Pulse:
    target: Expr
    ms: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class OpenFile:
    lun: Expr
    args: tuple[Expr, ...]
    withs: tuple[WithAssign | WithCond, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class CloseFile:
    lun: Expr
    span: Span


Stmt = Assign | CallStmt | If | Select | For | While | Repeat | Goto | Label | Return | ExitCycle
Stmt = Stmt | CycleMark | Delay | WaitFor | SemStmt | Write | Read | Hand | Move | ConditionDef
Stmt = Stmt | CondStmt | ArmStmt | ProgStmt | Pulse | OpenFile | CloseFile | SignalStmt

# ------------------------------------------------------------------ declarations


@dataclass(frozen=True, slots=True)
class ConstDecl:
    name: str
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class VarDecl:
    """One declared name (``a, b : T`` yields two VarDecls sharing the type)."""

    name: str
    type: TypeRef
    init: Expr | None
    nosave: bool
    exported_from: str | None
    is_global: bool
    span: Span


@dataclass(frozen=True, slots=True)
class FieldDecl:
    name: str
    type: TypeRef | None  # None for a predefined node field ($MAIN_POS, ...)
    span: Span


@dataclass(frozen=True, slots=True)
class RecordDecl:
    name: str
    fields: tuple[FieldDecl, ...]
    is_node: bool
    span: Span


@dataclass(frozen=True, slots=True)
class Param:
    name: str
    type: TypeRef
    span: Span


@dataclass(frozen=True, slots=True)
class Routine:
    name: str
    params: tuple[Param, ...]
    ret: TypeRef | None
    exported_from: str | None
    consts: tuple[ConstDecl, ...]
    vars: tuple[VarDecl, ...]
    body: tuple[Stmt, ...] | None  # None: a declaration only
    end_name: str | None
    span: Span


@dataclass(frozen=True, slots=True)
class ProgAttr:
    name: str  # upper case, '&PA' kept with its ampersand
    value: Expr | None
    span: Span


@dataclass(frozen=True, slots=True)
class Import:
    """``IMPORT 'prog'``: prog's exported names are usable here."""

    name: str
    span: Span


@dataclass(frozen=True, slots=True)
class Program:
    name: str
    attrs: tuple[ProgAttr, ...]
    imports: tuple[str, ...]
    consts: tuple[ConstDecl, ...]
    types: tuple[RecordDecl, ...]
    vars: tuple[VarDecl, ...]
    routines: tuple[Routine, ...]
    body: tuple[Stmt, ...]
    begin_cycle: bool
    end_name: str
    end_span: Span
    span: Span
    import_decls: tuple[Import, ...] = ()  # the IMPORT clauses with their spans
