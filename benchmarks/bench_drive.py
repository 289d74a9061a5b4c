"""Benchmark: the sampled-data closed loop (gearctl.drive) against today's continuous loop.

Same closed loop (default pair, energy-foundation plant, case 1, nominal load), same horizon and
RK4 step (1e-6 s); the continuous loop evaluates the law at every RK4 stage, the sampled loop
once per sample (Ts = 100 us, ZOH, delay 1 sample, 30 N*m saturation, 2 kHz current loop) with
the RK4 substeps of the plant folded inside one compiled mapaccum over the samples. Compile time
is reported separately (it is cached on disk by content hash). The sampled loop runs twice: RK4
at 1 us and the adaptive path (``method='auto'``: DOPRI5 per zero-order-hold segment, sample
instants and stiffness jumps as events, rtol 1e-6). The laws run are the baseline and
the thesis' pinion law without delay (at 10 kHz the gear law diverges, and the pinion law too
with one sample of delay: see ``gearctl margins``).

The continuous loop runs with both integrators too (RK4 at 1 us and the adaptive DOPRI5 at its
default rtol), so each sampled path is compared with its continuous counterpart.

Usage: ``python benchmarks/bench_drive.py [--quick]`` (quick: 0.2 s instead of 3 s, the baseline
only).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short horizon (smoke test)")
    args = ap.parse_args()
    from gearctl.drive.options import DriveOptions
    from gearctl.drive.sampled import simulate_sampled
    from gearctl.sim.cases import build_loop, scenario
    from gearctl.sim.integrate import integrate

    t_end = 0.2 if args.quick else 3.0
    print(f"horizon {t_end:g} s, RK4 dt = 1e-6 s ({t_end / 1e-6:,.0f} steps); machine shared, "
          "wall times are upper bounds")
    runs = (("baseline", 1),) if args.quick else (("baseline", 1), ("pinion", 0))
    for law, delay in runs:
        cfg = scenario(case=1, controller=law, t_end=t_end, load_knowledge="nominal",
                       output_rate=20000)
        loop = build_loop(cfg)
        integrate(loop, t_end=min(t_end, 0.01), dt=1e-6, output_rate=20000)  # compile + warm
        t0 = time.perf_counter()
        cont = integrate(loop, t_end=t_end, dt=1e-6, output_rate=20000)
        t_cont = time.perf_counter() - t0
        opts = DriveOptions(1e-4, delay, torque_limit=30.0, current_bandwidth=2000.0)
        integrate(loop, t_end=min(t_end, 0.01), method="auto", output_rate=20000)  # compile + warm
        t0 = time.perf_counter()
        cont_a = integrate(loop, t_end=t_end, method="auto", output_rate=20000)
        t_cont_a = time.perf_counter() - t0
        line = [f"{law:8s} continuous rk4 {t_cont:7.3f} s ({cont.steps / t_cont / 1e6:5.2f} M steps/s), "
                f"continuous auto {t_cont_a:7.3f} s ({cont_a.steps} steps)"]
        summ = {}
        for method in ("rk4", "auto"):
            first = simulate_sampled(loop, opts, t_end=min(t_end, 0.01), dt=1e-6, output_rate=20000,
                                     method=method)
            t0 = time.perf_counter()
            samp = simulate_sampled(loop, opts, t_end=t_end, dt=1e-6, output_rate=20000, method=method)
            t_samp = time.perf_counter() - t0
            info = samp.result.info
            summ[method] = samp.summary()
            line.append(f"  sampled {method} (Ts=100us, delay {delay}): {t_samp:7.3f} s whole call, "
                        f"{info['wall_time_s']:.3f} s integrating, {info['steps']} steps "
                        f"({info['rejected_steps']} rejected), "
                        f"compile {first.result.info['compile_time_s']:.2f} s "
                        f"-> whole call {t_cont / t_samp:.2f}x the continuous rk4 loop's speed, "
                        f"{t_cont_a / t_samp:.2f}x the continuous auto loop's")
        a, b = summ["rk4"], summ["auto"]
        line.append(f"  agreement: ripple p2p {a['gear_speed_ripple_p2p_rad_per_s']:.6g} (rk4) vs "
                    f"{b['gear_speed_ripple_p2p_rad_per_s']:.6g} (auto) rad/s; final pinion speed "
                    f"{a['final_pinion_speed_rad_per_s']:.9g} vs "
                    f"{b['final_pinion_speed_rad_per_s']:.9g} rad/s; "
                    f"peak requested torque {a['peak_requested_torque_N_m']:.4g} vs "
                    f"{b['peak_requested_torque_N_m']:.4g} N*m")
        print("\n".join(line), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
