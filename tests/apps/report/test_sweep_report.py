"""What a sweep says (apps/report/sweep.py): its statistics, the answer, the worse-than-baseline list, its outputs."""

from __future__ import annotations

import json

import pytest

from multipoint_ctrl.apps.report import sweep as sweep_report
from multipoint_ctrl.apps.sweep.run import SCHEMA_FIELDS, run_scenario
from multipoint_ctrl.apps.sweep.space import sample_scenarios

DURATION = 0.4  # [s]: short runs; the pulse is over at 0.2 s


def _record(i: int, ratio: float, mp_hit: bool = False, as_hit: bool = False, case: str = "square") -> dict:
    r = {k: None for k, _ in SCHEMA_FIELDS}
    r.update(
        id=f"x-{i}", space="paper", seed=0, index=i, arm="planar_6link", status="ok", mp_case=case, cond_J=50.0,
        force_magnitude=10.0, gap=0.06, disturbance_point="end", gains="desired", profile="pulse", ratio_v1=ratio,
        ratio_end=1.0, mp_collided=mp_hit, as_collided=as_hit, mp_finite=True, as_finite=True,
        mp_fallback_count=0, mp_saturation_count=0,
    )  # fmt: skip
    return r


def test_analysis_finds_every_scenario_worse_than_the_baseline():
    recs = [_record(i, 0.3) for i in range(8)]
    recs += [_record(8, 1.4), _record(9, 0.5, mp_hit=True), _record(10, 0.5, mp_hit=True, as_hit=True)]
    worse = sweep_report.worse_than_baseline(recs)
    assert [r["id"] for r, _ in worse] == ["x-8", "x-9"]
    a = sweep_report.analyse(recs)
    assert a["overall"]["share_ratio_below_1"] == pytest.approx(10 / 11)
    assert a["overall"]["mp_only_collided"] == 1 and a["worse_than_baseline"] == 2
    assert "91 %" in a["answer"]


def test_a_sweep_where_no_run_finished_still_writes_its_report(tmp_path):
    """Every run over its time limit: the figures, the table and the report say so; nothing raises
    (the scatter on log axes had no data to scale)."""
    records = [run_scenario(s, time_limit=1e-3) for s in sample_scenarios("paper", 2, seed=5, duration=DURATION)]
    assert {r["status"] for r in records} == {"timeout"}
    paths = sweep_report.write_outputs(tmp_path, records, command="test")
    for path in paths.values():
        assert path.stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["answer"].startswith("No valid run among 2")
