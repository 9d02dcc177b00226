"""Fast start: `vrc check` imports no numpy and no other command (no heavy package either:
test_check_start.py), `vrc --help` lists every command, and a run does not parse the EDS (its
dictionary is built from the table the file is written from, drives/eds.py)."""

from __future__ import annotations

import subprocess
import sys

import canopen
from vrc.drives import eds

from tests.controller.start_probe import probe


def test_check_imports_no_numpy_and_no_other_command(tmp_path):
    # numpy alone costs a start ~0.15 s: checking a program never computes with poses
    program = tmp_path / "six.pdl"
    program.write_text("PROGRAM six\nVAR p : POSITION\nBEGIN\n  p := POS(1, 2, 3, 0, 90, 0, '')\n"
                       "  p.X := 5\nEND six\n")
    result = probe(tmp_path, "check", str(program))
    modules = result["modules"]
    assert result["code"] == 0
    assert "vrc.interpreter.checker" in modules
    assert not any(m == "numpy" or m.startswith("numpy.") for m in modules)
    others = {m for m in modules if m.startswith("vrc.controller.commands.")}
    assert others == {"vrc.controller.commands.check"}
    assert not any(m.startswith(("vrc.controller.bench", "vrc.planner", "lark.tools")) for m in
                   modules)


def test_help_still_lists_every_command():
    proc = subprocess.run([sys.executable, "-m", "vrc.controller.cli", "--help"],
                          capture_output=True, text=True, check=True, timeout=120)
    for name in ("run", "check", "pendant", "robots", "bench", "servo", "drives", "replay"):
        assert f"    {name}" in proc.stdout


def test_the_shared_dictionary_equals_canopens_own_parse_for_every_node_id():
    def dump(od):
        return {(o.index, v.subindex): (v.name, v.default, v.data_type, v.access_type, v.min,
                                        v.max, v.pdo_mappable, v.relative)
                for o in od.values()
                for v in (o.values() if hasattr(o, "subindices") else [o])}

    for node_id in (1, 2, 6, 64, 127):
        assert dump(eds.load_od(node_id)) == dump(canopen.import_od(str(eds.EDS_PATH), node_id))


def test_a_run_does_not_parse_the_eds(monkeypatch):
    import canopen.node.base
    from vrc.controller.model import load_robot
    from vrc.controller.servo import ControlLaw
    from vrc.controller.sim import ServoSim

    calls = []
    real = canopen.import_od

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(canopen, "import_od", counting)  # the drives' EDS loader
    monkeypatch.setattr(canopen.node.base, "import_od", counting)  # canopen's RemoteNode
    eds._parsed.cache_clear()
    eds.load_od.cache_clear()
    robot = load_robot("puma560")
    sim = ServoSim(robot, ControlLaw.DECENTRALIZED)
    try:
        sim.start(robot.home)
    finally:
        sim.close()
    assert calls == []  # (the dictionary is equal to canopen's parse: test_eds_built.py)
