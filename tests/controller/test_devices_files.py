"""UD: files, LUNs and the binary layout, in lock-step (no sockets, no wall clock).

Two programs share the UD: folder: one writes a text and a binary file, the other reads them
back; a path that leaves the UD: folder is refused with $FL_STS; byte layouts are checked
against IEEE-754 bit patterns written out by hand.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from vrc.controller.devices import HostDevices
from vrc.controller.devices.ud import resolve
from vrc.interpreter.api import check_source
from vrc.interpreter.device_codes import FlStatus
from vrc.interpreter.errors import PdlRuntimeError
from vrc.interpreter.lun import decode_binary, encode_binary
from vrc.interpreter.ports import DeviceError
from vrc.interpreter.runtime import Runtime

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "interpreter"))
from pdl_fakes import Clock, FakeArm, FakeIo

WRITER = """PROGRAM writer NOHOLD
VAR lun, i : INTEGER
  done : BOOLEAN (FALSE) EXPORTED FROM writer
BEGIN
  OPEN FILE lun ('UD:data\\\\log.txt', 'w')
  FOR i := 1 TO 3 DO
    WRITE lun ('line ', i, NL)
  ENDFOR
  CLOSE FILE lun
  OPEN FILE lun ('UD:data\\\\rec.bin', 'w'), WITH $FL_BINARY = TRUE, ENDOPEN
  WRITE lun (7, 1.5, 'AB', -2::2)
  CLOSE FILE lun
  done := TRUE
END writer
"""

READER = """PROGRAM reader NOHOLD
VAR lun, n, k : INTEGER
  r : REAL
  s, t : STRING[20]
  lines : ARRAY[3] OF STRING[20]
  done : BOOLEAN EXPORTED FROM writer
BEGIN
  WAIT FOR done
  OPEN FILE lun ('UD:data/log.txt', 'r')
  FOR n := 1 TO 3 DO
    READ lun (lines[n])
  ENDFOR
  CLOSE FILE lun
  OPEN FILE lun ('UD:data\\\\rec.bin', 'r'), WITH $FL_BINARY = TRUE, ENDOPEN
  READ lun (n::4, r::4, s::2, k::2)
  CLOSE FILE lun
  ENCODE(t, n, '/', k)
  $ERROR := 0
  ERR_TRAP_ON(39960)
  OPEN FILE lun ('UD:..\\\\..\\\\outside.txt', 'r')
  ERR_TRAP_OFF(39960)
END reader
"""


def _runtime(tmp_path: Path, *sources: str) -> Runtime:
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock), devices=HostDevices(tmp_path))
    for i, text in enumerate(sources):
        program, diags = check_source(text, f"p{i}.pdl", ("WRITER", "READER"))
        assert program is not None, diags
        rt.load(program)
    return rt


def _run(rt: Runtime, steps: int = 50) -> None:
    for k in range(steps):
        rt.step(k * 0.01)


def test_a_file_written_by_one_program_is_read_by_another(tmp_path):
    (tmp_path / "data").mkdir()
    rt = _runtime(tmp_path, WRITER, READER)
    rt.activate("reader")  # waits for the writer's shared flag
    rt.activate("writer")
    _run(rt)
    assert (tmp_path / "data" / "log.txt").read_text() == "line 1\nline 2\nline 3\n"
    raw = (tmp_path / "data" / "rec.bin").read_bytes()
    # 7 as a 4-byte little-endian INTEGER, 1.5 as IEEE-754 single (0x3FC00000), the string's
    # two bytes, -2 in two bytes
    assert raw == bytes([7, 0, 0, 0, 0x00, 0x00, 0xC0, 0x3F, 0x41, 0x42, 0xFE, 0xFF])
    cells = rt.compiled["READER"].cells
    assert [cells["LINES"].v.items[i] for i in range(3)] == ["line 1", "line 2", "line 3"]
    assert (cells["N"].v, cells["R"].v, cells["S"].v, cells["K"].v) == (7, 1.5, "AB", -2)
    assert cells["T"].v == "7/-2"
    reader = rt.running["READER"]
    assert reader.sv["$ERROR"] == 39960 and reader.sv["$FL_STS"] == FlStatus.ACCESS
    assert not (tmp_path.parent / "outside.txt").exists()
    assert rt.luns == {}  # every LUN closed


def test_untrapped_path_escape_is_a_run_time_error_at_the_statement(tmp_path):
    text = "PROGRAM esc NOHOLD\nVAR lun : INTEGER\nBEGIN\n  OPEN FILE lun ('UD:/../x', 'w')\n" \
           "END esc\n"
    rt = _runtime(tmp_path, text)
    rt.activate("esc")
    with pytest.raises(PdlRuntimeError) as info:
        _run(rt, 2)
    assert info.value.span.line == 4
    assert "outside the UD: folder" in info.value.message and "$FL_STS 15402" in \
        info.value.message


def test_resolve_keeps_paths_inside_ud(tmp_path):
    assert resolve(tmp_path, "UD:\\USR\\a.pdl") == (tmp_path / "USR" / "a.pdl").resolve()
    for bad in ("UD:..\\x", "UD:a/../../x", "NETT:", "TD:x"):
        with pytest.raises(DeviceError) as info:
            resolve(tmp_path, bad)
        assert info.value.status == FlStatus.ACCESS


def test_binary_layout_matches_ieee754_and_twos_complement():
    assert encode_binary(1.0, None, False) == bytes([0, 0, 0x80, 0x3F])
    assert encode_binary(1.0, None, True) == bytes([0x3F, 0x80, 0, 0])  # $FL_SWAP
    assert encode_binary(-1, 4, False) == b"\xff\xff\xff\xff"
    assert encode_binary(0x40000, None, False) == bytes([0, 0, 4, 0])
    assert encode_binary("R", None, False) == b"R"
    assert decode_binary("INTEGER", b"\xfe\xff", False) == -2
    assert decode_binary("REAL", bytes([0, 0, 0xC0, 0x3F]), False) == 1.5
