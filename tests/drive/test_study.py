"""The drive study's bracketing and bisection logic (gearctl.drive.study), on a synthetic plant,
and the [drive_study] table's validation."""

from __future__ import annotations

import math

import pytest

import gearctl.drive.study as study
from gearctl.errors import InputError


def fake_point(task):
    """gear: stable iff Ts <= 20 us, ripple 0.002 Ts[us]; baseline: stable, ripple 0.03 rad/s;
    so the gear law beats the baseline iff Ts <= 14 us."""
    pt, _ = task
    calls.append(pt)
    if pt.law == "baseline":
        return {"law": pt.law, "sample_time_us": pt.sample_time_us, "delay": pt.delay,
                "sample_rate_Hz": pt.rate_hz, "stable": True, "gear_speed_ripple_p2p_rad_per_s": 0.03}
    ok = pt.sample_time_us <= 20
    return {"law": pt.law, "sample_time_us": pt.sample_time_us, "delay": pt.delay,
            "sample_rate_Hz": pt.rate_hz, "stable": ok,
            "gear_speed_ripple_p2p_rad_per_s": 0.002 * pt.sample_time_us if ok else math.nan}


calls: list = []


def test_lowest_rates_bracket_and_bisect_to_whole_microseconds(monkeypatch):
    calls.clear()
    monkeypatch.setattr(study, "_run_point", fake_point)
    res = study.lowest_rates(("baseline", "gear"), (0,))
    base, gear = res["table"]
    assert base["stable_lowest_Hz"] == 5e3 and base["stable_fails_at_Hz"] is None
    assert gear["stable_lowest_Hz"] == pytest.approx(1e6 / 20)
    assert gear["stable_fails_at_Hz"] == pytest.approx(1e6 / 21)
    assert gear["beats_baseline_lowest_Hz"] == pytest.approx(1e6 / 14)
    assert gear["beats_baseline_fails_at_Hz"] == pytest.approx(1e6 / 15)
    assert gear["stable_monotone_on_grid"] and gear["beats_baseline_monotone_on_grid"]
    # each bisection point of the gear law also ran the baseline at the same rate
    refined = {r["sample_time_us"] for r in res["refine"] if r["law"] == "gear"}
    assert refined and all(any(c.law == "baseline" and c.sample_time_us == us for c in calls)
                           for us in refined)
    text = study.format_table(res["table"])
    assert "(47.62, 50]" in text and "(66.67, 71.43]" in text


def test_a_law_that_never_passes_says_so(monkeypatch):
    monkeypatch.setattr(study, "_run_point", fake_point)
    res = study.lowest_rates(("baseline", "gear"), (1,), rates=(5e3, 10e3, 20e3))
    gear = res["table"][1]
    assert gear["stable_lowest_Hz"] is None and gear["stable_fails_at_Hz"] == 20e3
    assert "never" in study.format_table(res["table"])


def test_drive_study_table_is_validated(tmp_path):
    from gearctl.config import load_config

    p = tmp_path / "c.toml"
    p.write_text('[drive]\nsample_time = "100us"\n[drive_study]\nrates = ["10kHz", "2MHz"]\n')
    with pytest.raises(InputError, match=r"drive_study.rates\[1\]"):
        load_config(p)
    p.write_text('[drive]\nsample_time = "100us"\n[drive_study]\ndelays = [2]\n')
    with pytest.raises(InputError, match=r"drive_study.delays\[0\]"):
        load_config(p)
    p.write_text('[drive]\nsample_time = "100us"\n[drive_study]\nrates = ["10kHz", "20kHz"]\n')
    assert load_config(p).drive_study.rates == (1e4, 2e4)


def test_run_stage_study_writes_json_figure_and_report(monkeypatch, tmp_path):
    """The drive stage's [drive_study] hook (gearctl.run.stages._drive_study) and the report's
    drive-study section, on the synthetic plant above."""
    import json
    import types

    from gearctl.config import load_config_text
    from gearctl.report.html import HtmlReport
    from gearctl.report.run_report import _drive_study, drive_study_html
    from gearctl.run.stages import _drive_study as stage_study

    monkeypatch.setattr(study, "_run_point", fake_point)
    cfg = load_config_text('[controller]\nlaws = ["gear"]\n[drive]\nsample_time = "100us"\n'
                           '[drive_study]\nrates = ["5kHz", "10kHz", "20kHz", "40kHz", "50kHz", '
                           '"100kHz", "200kHz"]\ndelays = [0]\n')
    written, notes = {}, []

    def write_json(name, obj):
        written[name] = json.loads(json.dumps(obj, default=str))
        return tmp_path / name

    run = types.SimpleNamespace(quick=False, config=cfg, out_dir=tmp_path, say=lambda s: None,
                                note=notes.append, write_json=write_json, track=lambda p: p)
    res = stage_study(run, cfg.drive_study)
    gear = next(e for e in res["table"] if e["law"] == "gear")
    assert gear["beats_baseline_lowest_Hz"] == pytest.approx(1e6 / 14)  # the baseline was added
    assert "drive_study.json" in written and (tmp_path / "drive_study.png").stat().st_size > 5000
    assert any("default pair and plant" in n for n in notes)
    html = drive_study_html(res)
    assert "(66.67, 71.43] kHz" in html and "(47.62, 50] kHz" in html
    page = HtmlReport("t")
    _drive_study(page, res, tmp_path)
    text = page.to_html()
    assert "lowest sample rate" in text and "<img" in text
