"""The filter benchmark reports the figures the issue names (values are not asserted)."""

from __future__ import annotations

import json

from studio.bench.filter import bench_filter


def test_bench_filter_reports_step_times_for_the_filter_and_mink_side_by_side():
    figures = bench_filter(quick=True)
    json.dumps(figures)
    for name in ("mirror", "buried"):
        s = figures["scenarios"][name]
        for key in ("step_us", "step_us_spheres", "step_us_osqp", "mink_step_us"):
            assert set(s[key]) == {"p50", "p99"}
        assert s["mink_over_filter_p50"] > 0 and s["closed_loop"]["status"]
