"""Drive studies (issue 15.4): stability and ripple over the drive's parameters, lowest rates.

Every point is one sampled-data run (:func:`gearctl.drive.sampled.simulate_sampled`) of the
default plant and pair, case 1 (constant 20 N*m; the law assumes the nominal load), the default
run-up to 400 rad/s at 3 s, the steady window from 3 s + ``settling``. Sensors: the motor
(pinion) encoder only, ``counts`` counts/rev: the baseline differentiates it through a 2 kHz
first-order low-pass, the model-based laws run on the discrete EKF of their own CasADi model
(:mod:`gearctl.drive.observers`). No torque limit (a law's demand is reported, not clipped).

A point "is stable" when the run neither diverges nor drifts: final pinion speed within 1 % of
the reference (400 rad/s) and a finite gear-speed ripple below ``max_ripple``. A law "beats the baseline" at a
point when it is stable and its gear-speed ripple peak-to-peak (full rate, steady window) is below
that of the *sampled* baseline at the same rate, delay, encoder and current loop.

Sample times are whole microseconds (so the RK4 path at 1 us can rerun any point); the lowest
rates are found on a coarse grid and refined by bisection on the sample time between the last
failing and the first passing rate, which assumes the predicate is monotone in the rate between
them (it is checked on the grid, not between grid points).

Points are cached on disk (``ResultCache('drive-study')``, keyed by every setting and
:data:`STUDY_VERSION`) and run on ``gearctl._pool.run_tasks`` workers; Ctrl-C stops the study
with the finished points kept in the cache.

``python -m gearctl.drive.study [--quick] [--workers N] [--out DIR]`` runs the lowest-rate search
and prints its table (and writes ``drive_study.json`` and a figure into DIR).
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from gearctl.errors import DivergenceError

__all__ = ["RATES_HZ", "STUDY_VERSION", "StudyPoint", "StudySettings", "format_table", "grid_study",
           "lowest_rates", "run_points", "sample_rate_study"]

#: Coarse grid of sample rates [Hz] (each a whole number of microseconds).
RATES_HZ = (5e3, 10e3, 20e3, 40e3, 50e3, 100e3, 200e3)
#: Bumped when a study point's definition changes (invalidates the cache).
STUDY_VERSION = 2


@dataclass(frozen=True)
class StudySettings:
    """What every point of a study shares.

    Attributes
    ----------
    t_end : float
        Horizon [s] (the run-up ends at 3 s).
    settling : float
        Settling time after the run-up before the steady window [s].
    method : str
        Integrator of the sampled loop: 'auto' (DOPRI5 per ZOH segment) or 'rk4' (at 1 us).
    max_ripple : float
        Ripple p2p above which a run counts as unstable [rad/s].
    baseline_filter_hz : float
        Bandwidth of the baseline's speed filter on the encoder difference [Hz].
    """

    t_end: float = 4.5
    settling: float = 0.5
    method: str = "auto"
    max_ripple: float = 10.0
    baseline_filter_hz: float = 2000.0


@dataclass(frozen=True)
class StudyPoint:
    """One run: a law at a sample time (whole microseconds), delay, encoder and current loop."""

    law: str
    sample_time_us: int
    delay: int = 0
    counts: int = 131072
    current_bandwidth_hz: float | None = None

    @property
    def rate_hz(self) -> float:
        return 1e6 / self.sample_time_us

    def baseline(self) -> StudyPoint:
        return StudyPoint("baseline", self.sample_time_us, self.delay, self.counts,
                          self.current_bandwidth_hz)


def _us(rate_hz: float) -> int:
    n = round(1e6 / rate_hz)
    if n < 1:
        from gearctl.errors import InputError

        raise InputError(f"a study sample rate must be <= 1 MHz (got {rate_hz:g} Hz)")
    return int(n)


def _run_point(task: tuple[StudyPoint, StudySettings]) -> dict[str, Any]:
    """One point, from the cache or simulated (top level: it runs in pool workers)."""
    from gearctl._cache import ResultCache
    from gearctl.drive.options import DriveOptions
    from gearctl.drive.sampled import simulate_sampled
    from gearctl.sim.cases import scenario

    pt, st = task
    key = {"version": STUDY_VERSION, "point": asdict(pt), "settings": asdict(st)}
    cache = ResultCache("drive-study")
    hit = cache.get(key)
    if hit is not None:
        return dict(hit[1], cached=True)
    base = pt.law == "baseline"
    opts = DriveOptions(pt.sample_time_us * 1e-6, pt.delay, encoder_counts=pt.counts, measure="pinion",
                        observer="none" if base else "ekf",
                        speed_filter_bandwidth=st.baseline_filter_hz if base else None,
                        current_bandwidth=pt.current_bandwidth_hz)
    cfg = scenario(case=1, controller=pt.law, t_end=st.t_end, settling=st.settling,
                   load_knowledge="nominal", output_rate=10000)
    row: dict[str, Any] = {**asdict(pt), "sample_rate_Hz": pt.rate_hz, "method": st.method}
    try:
        r = simulate_sampled(cfg, opts, dt=1e-6, method=st.method,
                             desc=f"{pt.law} {pt.rate_hz / 1e3:.4g} kHz")
    except DivergenceError as exc:
        row.update(stable=False, diverged_at_s=exc.time, gear_speed_ripple_p2p_rad_per_s=math.nan)
    else:
        s = r.summary()
        ripple = s["gear_speed_ripple_p2p_rad_per_s"]
        w_ref = float(r.result.signals["omega1_ref"][-1])
        ok = (abs(s["final_pinion_speed_rad_per_s"] - w_ref) < 0.01 * abs(w_ref) and math.isfinite(ripple)
              and ripple < st.max_ripple)
        row.update(stable=bool(ok), gear_speed_ripple_p2p_rad_per_s=ripple,
                   gear_speed_ripple_rms_rad_per_s=s["gear_speed_ripple_rms_rad_per_s"],
                   final_pinion_speed_rad_per_s=s["final_pinion_speed_rad_per_s"],
                   rms_input_torque_steady_N_m=s["rms_input_torque_steady_N_m"],
                   peak_requested_torque_N_m=s["peak_requested_torque_N_m"],
                   steps=s.get("steps"), wall_time_s=s.get("wall_time_s"))
    cache.put(key, {}, row)
    return dict(row, cached=False)


def run_points(points: Sequence[StudyPoint], settings: StudySettings | None = None,
               workers: int = 1, desc: str = "drive study") -> list[dict[str, Any]]:
    """Rows of ``points`` (in order), each cached; Ctrl-C raises KeyboardInterrupt (finished
    points stay cached). A point that fails with an error other than divergence raises it."""
    from gearctl._pool import run_tasks

    st = settings or StudySettings()
    uniq = list(dict.fromkeys(points))
    rows: dict[StudyPoint, dict[str, Any]] = {}
    for i, ok, value in run_tasks(_run_point, [(p, st) for p in uniq], workers, desc):
        if not ok:
            raise value
        rows[uniq[i]] = value
    return [rows[p] for p in points]


def grid_study(laws: Sequence[str] = ("baseline", "pinion", "gear"), rates: Sequence[float] = RATES_HZ,
               delays: Sequence[int] = (0, 1), counts: Sequence[int] = (131072,),
               bandwidths: Sequence[float | None] = (None,), settings: StudySettings | None = None,
               workers: int = 1) -> list[dict[str, Any]]:
    """The full factorial laws x rates x delays x counts x current-loop bandwidths; each row
    also carries ``beats_baseline`` (against the baseline row of the same drive settings)."""
    pts = [StudyPoint(law, _us(r), d, c, b)
           for law, r, d, c, b in itertools.product(laws, rates, delays, counts, bandwidths)]
    pts_all = pts + [p.baseline() for p in pts if p.law != "baseline"]
    rows = run_points(pts_all, settings, workers)
    by = dict(zip(pts_all, rows))
    out = []
    for p in pts:
        row = dict(by[p])
        if p.law != "baseline":
            row["beats_baseline"] = _beats(row, by[p.baseline()])
        out.append(row)
    return out


def _beats(row: dict[str, Any], base: dict[str, Any]) -> bool:
    r, b = row["gear_speed_ripple_p2p_rad_per_s"], base["gear_speed_ripple_p2p_rad_per_s"]
    return bool(row["stable"] and (not base["stable"] or r < b))


def _bisect(law: str, delay: int, fail_us: int, pass_us: int, pred: Any, st: StudySettings,
            workers: int, counts: int, bandwidth: float | None) -> tuple[int, int, list[dict]]:
    """Narrow (fail_us > pass_us) to adjacent whole microseconds; returns (fail, pass, rows)."""
    rows = []
    while fail_us - pass_us > 1:
        mid = round(math.sqrt(fail_us * pass_us))
        mid = min(max(mid, pass_us + 1), fail_us - 1)
        p = StudyPoint(law, mid, delay, counts, bandwidth)
        pts = [p] + ([p.baseline()] if law != "baseline" else [])
        res = run_points(pts, st, workers, desc=f"{law} d{delay} {1e3 / mid:.4g} kHz")
        rows.extend(res)
        if pred(*res):
            pass_us = mid
        else:
            fail_us = mid
    return fail_us, pass_us, rows


def lowest_rates(laws: Sequence[str] = ("baseline", "pinion", "gear"), delays: Sequence[int] = (0, 1),
                 rates: Sequence[float] = RATES_HZ, counts: int = 131072,
                 bandwidth: float | None = None, settings: StudySettings | None = None,
                 workers: int = 1, refine: bool = True) -> dict[str, Any]:
    """The lowest sample rate at which each law is stable, and at which it beats the baseline.

    Returns ``{"grid": rows, "refine": rows, "table": [...]}``; each table entry has ``law``,
    ``delay_samples``, and for ``stable`` and ``beats_baseline`` the bracket
    (``..._fails_at_Hz``, ``..._lowest_Hz``): the highest rate tried that fails and the lowest
    that passes (None: every rate tried passes / none does).
    """
    st = settings or StudySettings()
    grid = grid_study(laws, rates, delays, (counts,), (bandwidth,), st, workers)
    extra: list[dict[str, Any]] = []
    table = []
    for law in laws:
        for delay in delays:
            rows = sorted((r for r in grid if r["law"] == law and r["delay"] == delay),
                          key=lambda r: r["sample_rate_Hz"])
            entry: dict[str, Any] = {"law": law, "delay_samples": delay, "counts": counts,
                                     "current_bandwidth_Hz": bandwidth}
            preds = {"stable": lambda r, *b: bool(r["stable"])}
            if law != "baseline":
                preds["beats_baseline"] = lambda r, b: _beats(r, b)
            for name, pred in preds.items():
                flags = [bool(r[name]) for r in rows]
                if not any(flags):
                    entry[f"{name}_lowest_Hz"] = None
                    entry[f"{name}_fails_at_Hz"] = rows[-1]["sample_rate_Hz"]
                    continue
                first = flags.index(True)
                entry[f"{name}_monotone_on_grid"] = all(flags[first:])
                if first == 0:
                    entry[f"{name}_lowest_Hz"] = rows[0]["sample_rate_Hz"]
                    entry[f"{name}_fails_at_Hz"] = None
                    continue
                fail_us, pass_us = rows[first - 1]["sample_time_us"], rows[first]["sample_time_us"]
                if refine:
                    fail_us, pass_us, more = _bisect(law, delay, fail_us, pass_us, pred, st, workers,
                                                     counts, bandwidth)
                    extra.extend(more)
                entry[f"{name}_lowest_Hz"] = 1e6 / pass_us
                entry[f"{name}_fails_at_Hz"] = 1e6 / fail_us
            table.append(entry)
    return {"grid": grid, "refine": extra, "table": table, "settings": asdict(st)}


def sample_rate_study(laws: Sequence[str] = ("baseline", "pinion", "gear"),
                      rates: Sequence[float] = RATES_HZ, delays: Sequence[int] = (0, 1),
                      t_end: float = 4.5, settling: float = 0.5, counts: int = 131072,
                      max_ripple: float = 10.0, out: Any = None, method: str = "auto",
                      workers: int = 1) -> list[dict[str, Any]]:
    """One row per (law, rate, delay) of the coarse grid (``out``: a file to stream JSON lines)."""
    import json

    st = StudySettings(t_end, settling, method, max_ripple)
    rows = grid_study(laws, rates, delays, (counts,), (None,), st, workers)
    if out is not None:
        for row in rows:
            out.write(json.dumps(row) + "\n")
        out.flush()
    return rows


def format_table(table: Sequence[dict[str, Any]]) -> str:
    """The lowest-rate table as text (rates in kHz; '(a, b]' = fails at a, passes at b)."""

    def bracket(e: dict[str, Any], name: str) -> str:
        lo, fail = e.get(f"{name}_lowest_Hz"), e.get(f"{name}_fails_at_Hz")
        if name not in ("stable",) and e["law"] == "baseline":
            return "-"
        if lo is None:
            return f"never (fails up to {fail / 1e3:g})"
        if fail is None:
            return f"<= {lo / 1e3:g} (lowest tried)"
        return f"({fail / 1e3:.4g}, {lo / 1e3:.4g}]"

    lines = [f"{'law':9s} {'delay':>5s}  {'stable from [kHz]':28s} {'beats baseline from [kHz]':28s}"]
    for e in table:
        lines.append(f"{e['law']:9s} {e['delay_samples']:5d}  {bracket(e, 'stable'):28s} "
                     f"{bracket(e, 'beats_baseline'):28s}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    import argparse
    from pathlib import Path

    from gearctl._io import atomic_write_json

    ap = argparse.ArgumentParser(prog="python -m gearctl.drive.study", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="0.5 s horizon, 2 rates (smoke test, no result)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--method", choices=("auto", "rk4"), default="auto")
    ap.add_argument("--out", default=None, help="directory for drive_study.json and the figure")
    a = ap.parse_args(argv)
    st = StudySettings(0.5 if a.quick else 4.5, 0.1 if a.quick else 0.5, a.method)
    res = lowest_rates(rates=RATES_HZ[:2] if a.quick else RATES_HZ, settings=st, workers=a.workers)
    print(format_table(res["table"]))
    if a.out:
        d = Path(a.out)
        d.mkdir(parents=True, exist_ok=True)
        atomic_write_json(d / "drive_study.json", res)
        from gearctl.drive.plot import study_figure

        study_figure(res, d / "drive_study.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
