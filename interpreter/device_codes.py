"""Error numbers and status values of files, sockets and trapped errors.

Where each value comes from (public programs, see ``shared/DEVICES.md``):

- ``ErrorCode`` are the numbers real programs give ``ERR_TRAP_ON`` and test in ``$ERROR``:
  39990 / 39991 / 39992 around ``READ`` of a socket (read failed / cancelled / timed out),
  40033 around ``WRITE`` and 40040 around ``DV_CNTRL`` (COMAU's ROS 2 driver servers, whose
  comments name them: "error 39990 : Error 15467 in read", "error 40033 : Error 15474 in
  write"). 43008 is the number the same servers pass to ``ERR_POST``.
- ``FlStatus`` are the ``$FL_STS`` / ``$DV_STS`` values those programs test: 15467 (read on a
  connection that is not up), 15468 (connection dropped during a read), 15470 (address already
  in use, after an accept), 15474 (write failed), 30767 (disconnect failed).
- Not found in public sources (vrc's own choice, documented here): the status of a file that
  does not exist (:attr:`FlStatus.NOT_FOUND`) or lies outside ``UD:``
  (:attr:`FlStatus.ACCESS`), of end of file on ``UD:`` (:attr:`FlStatus.EOF`), and the error
  numbers of a failed ``OPEN FILE`` / ``CLOSE FILE`` / file ``READ`` (:attr:`ErrorCode.OPEN`,
  :attr:`ErrorCode.FILE_READ`), of a bad ``SYS_CALL`` (:attr:`ErrorCode.SYS_CALL`) and of the
  generic run-time error a trap can catch (:attr:`ErrorCode.RUNTIME`).
"""

from __future__ import annotations

from enum import IntEnum


class ErrorCode(IntEnum):
    """PDL2 error numbers (``$ERROR``, ``ERR_TRAP_ON``, ``ERRORNUM``)."""

    READ = 39990  # READ of a socket failed ($FL_STS says why)
    READ_CANCELLED = 39991
    READ_TIMEOUT = 39992  # $DV_TOUT elapsed
    WRITE = 40033
    DV_CNTRL = 40040
    ERR_POST_DEFAULT = 43008
    OPEN = 39960  # vrc choice: OPEN FILE failed
    FILE_READ = 39961  # vrc choice: READ of a UD: file failed (end of file, bad data)
    SYS_CALL = 39962  # vrc choice: SYS_CALL failed
    RUNTIME = 36864  # vrc choice: any other run-time error (start of "program execution" range)


class FlStatus(IntEnum):
    """``$FL_STS`` / ``$DV_STS`` values."""

    OK = 0
    NOT_CONNECTED = 15467
    DISCONNECTED = 15468
    ADDRESS_IN_USE = 15470
    WRITE_FAILED = 15474
    DISCONNECT_FAILED = 30767
    NOT_FOUND = 15401  # vrc choice
    ACCESS = 15402  # vrc choice: path outside UD:
    EOF = 15403  # vrc choice
    BAD_DATA = 15404  # vrc choice: text that does not convert


class ErrorClass(IntEnum):
    """Classes of ``WHEN ERRORCLASS c``: the names are PDL2's, the values vrc's."""

    EC_ALL = 0
    EC_PROG = 1  # run-time errors of programs (ERR_POST included)
    EC_FILE = 2  # files and sockets
    EC_SYS = 3
    EC_TRAP = 4


def error_class(number: int) -> ErrorClass:
    """The class of an error number (files and sockets vs. program errors)."""
    if 39900 <= number < 40100 or 15400 <= number < 15500:
        return ErrorClass.EC_FILE
    return ErrorClass.EC_PROG
