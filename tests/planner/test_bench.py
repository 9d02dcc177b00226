"""`vrc bench planner` smoke test: the section runs and reports its three targeted figures."""

from __future__ import annotations

from vrc.controller.bench.planner import run


def test_bench_planner_reports_the_issue_figures():
    report = run(quick=True)
    rows = {r.metric: r for r in report.rows}
    for name, target in (("ptp_plan_ms", 1.0), ("linear_1s_100hz_plan_ms", 10.0),
                         ("time_optimal_1000_grid_ms", 25.0)):
        assert rows[name].target == target and rows[name].value > 0.0
    assert report.to_json_obj()["section"] == "planner"
