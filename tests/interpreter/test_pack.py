"""The seed's pack program (shared/PDL2.md §10), exactly as printed, against the fake arm."""

from __future__ import annotations

from pdl_helpers import GOLDEN, Rig
from vrc.interpreter.api import check_source, read_source
from vrc.interpreter.values import Position
from vrc.interpreter.varfile import get_variable, load_varfile

PRINTED = """PROGRAM pack
VAR
home, feeder, table, discard : POSITION
BEGIN CYCLE
MOVE TO home
OPEN HAND 1
WAIT FOR $DIN[1] = ON
-- signals feeder ready
MOVE TO feeder
CLOSE HAND 1
IF $DIN[2] = OFF THEN
-- determines if good part
MOVE TO table
ELSE
MOVE TO discard
ENDIF
OPEN HAND 1
-- drop part on table or in bin
END pack
"""

NAMES = ("HOME", "FEEDER", "TABLE", "DISCARD")


def _rig():
    rig = Rig("pack", move_time=0.5)
    assert load_varfile(GOLDEN / "pack.var", rig.rt, "pack") == list(NAMES)  # taught positions
    for i, name in enumerate(NAMES):
        assert get_variable(rig.rt, "pack", name) == Position(100.0 * i, 0.0, 500.0, 0.0, 90.0,
                                                              0.0, "")
    rig.rt.activate("pack")
    return rig


def _where(rig, req) -> str:
    return NAMES[int(req.target.x // 100)].lower()


def test_pack_is_the_printed_program_and_checks_clean():
    assert read_source(GOLDEN / "pack.pdl") == PRINTED
    _, diags = check_source(PRINTED, "pack.pdl")
    assert diags == []


def test_pack_blocks_at_wait_for_until_the_input_comes():
    rig = _rig()
    rig.run(3.0)
    assert rig.arm.log == ["move JOINT TO", "hand 1 OPEN"]  # home, open; then WAIT FOR
    rig.io.set_input("$DIN", 1, True)
    rig.run(3.5)
    assert rig.arm.log[2] == "move JOINT TO" and _where(rig, rig.arm.requests[1]) == "feeder"


def test_pack_request_order_over_two_cycles():
    rig = _rig()
    rig.io.set_input("$DIN", 1, True)
    seen: list[str] = []

    def record():
        while len(seen) < len(rig.arm.log):
            entry = rig.arm.log[len(seen)]
            if entry.startswith("move"):
                n = sum(e.startswith("move") for e in rig.arm.log[: len(seen) + 1])
                entry = _where(rig, rig.arm.requests[n - 1])
            seen.append(entry)

    # $DIN[2] OFF during the first cycle (good part), ON during the second (discard).
    while len(seen) < 12 and rig.clock.now < 20:
        moves = sum(e.startswith("move") for e in rig.arm.log)
        rig.io.set_input("$DIN", 2, moves >= 4)
        rig.run(rig.clock.now + 0.05)
        record()
    assert seen[:12] == [
        "home", "hand 1 OPEN", "feeder", "hand 1 CLOSE", "table", "hand 1 OPEN",
        "home", "hand 1 OPEN", "feeder", "hand 1 CLOSE", "discard", "hand 1 OPEN",
    ]
