"""`vrc servo` and `vrc bench servo` from the command line (`vrc.controller.cli.main`)."""

from __future__ import annotations

import json

from vrc.controller.bench.report import Better
from vrc.controller.cli import main


def test_vrc_servo_json_table_for_one_law(capsys):
    code = main(["servo", "--control", "computed-torque", "--mass-error", "0.2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["robot"] == "puma560" and out["fraction"] == 0.7
    labels = [row["law"] for row in out["rows"]]
    assert labels == ["computed-torque", "computed-torque, model mass x1.2"]
    exact, perturbed = out["rows"]
    assert exact["bus"] == "1 ms CAN FD" and exact["faults"] == []
    assert len(exact["rms_rad"]) == 6 and exact["max_all_rad"] == max(exact["max_rad"])
    assert exact["max_all_rad"] < perturbed["max_all_rad"] < 5e-3
    assert exact["max_all_rad"] < 1e-3


def test_vrc_servo_text_table_lists_rms_and_max_rows(capsys):
    assert main(["servo", "--control", "decentralized", "--mass-error", "0"]) == 0
    text = capsys.readouterr().out
    assert "decentralized rms" in text and "decentralized max" in text and "J6" in text
    assert "computed-torque" not in text


def test_vrc_servo_rejects_bad_arguments_without_traceback(capsys):
    assert main(["servo", "--fraction", "1.5"]) == 2
    err = capsys.readouterr().err
    assert "--fraction" in err and "Traceback" not in err
    assert main(["servo", "--robot", "no-such-robot"]) == 2
    assert "no-such-robot" in capsys.readouterr().err


def test_bench_servo_quick_reports_every_law(capsys):
    assert main(["bench", "servo", "--quick", "--json"]) == 0
    results = json.loads(capsys.readouterr().out)["servo"]["results"]
    factors = {k: v for k, v in results.items() if "real-time factor" in k}
    assert len(factors) == 7 and all(v["value"] > 0 for v in factors.values())
    assert {k.split()[0] for k in factors} >= {"cartesian", "hybrid", "parallel"}
    ct = next(v for k, v in factors.items() if k.startswith("computed-torque"))
    assert ct["target"] == 20.0 and ct["better"] == str(Better.HIGHER)
    p50 = [v["value"] for k, v in results.items() if k.endswith("p50")]
    p99 = [v["value"] for k, v in results.items() if k.endswith("p99")]
    assert len(p50) == 7 and all(0 < a <= b for a, b in zip(p50, p99, strict=True))


def test_vrc_servo_law_cartesian_table(capsys):
    assert main(["servo", "--law", "cartesian", "--mass-error", "0", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [r["law"] for r in rows] == ["computed-torque", "cartesian"]
    ct, cart = rows
    assert cart["faults"] == [] and 0 < cart["max_mm"] < 3 * ct["max_mm"] + 0.01
