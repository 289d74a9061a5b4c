"""Benchmark of gearctl.optimal (issue 16): gain optimisation vs grid search, MPC solve times.

    python benchmarks/bench_optimal.py [--quick]

1. Gain tuning of the gear law on the simulated window (default FE plant): IPOPT with exact
   gradients vs a grid over the same box -- simulated windows and wall time, and how many
   simulations the optimiser needed to get below the grid's best objective.
2. NMPC of the 2-DOF pair in the loop (gearctl.optimal.nmpc) at Ts = 0.1 ms, N = 10: per-sample
   solve time (mean, p99) for RTI with qrqp / osqp / hpipm and full convergence with IPOPT (the
   robust reference), FATROP and sqpmethod+hpipm; a solver that fails is reported with its status.

Timings are wall-clock on a shared machine: compare ratios, not absolute numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def bench_gains(quick: bool) -> dict:
    from gearctl.optimal import GainWindow, tune_gains

    if quick:
        win = GainWindow.from_scenario("gear", controller_stiffness="harmonics:5", t_settle=0.002,
                                       t_step=0.006, t_end=0.012, dt=1e-5)
        grid, max_iter = 2, 15  # smoke test: a capped IPOPT (reported as such)
    else:
        win = GainWindow.from_scenario("gear", controller_stiffness="harmonics:10")
        grid, max_iter = 3, 60
    t0 = time.perf_counter()
    res = tune_gains(win, grid=grid, max_iter=max_iter, allow_failure=True, quiet=True)
    wall = time.perf_counter() - t0
    s = res.summary()
    hit = res.n_simulations_to_grid_best
    print(f"gain tuning, gear law, window {win.info['t_end_s'] * 1e3:g} ms ({win.n_steps} RK4 steps)")
    print(f"  IPOPT  J = {res.objective:.6g}  {res.n_simulations} simulations, "
          f"{res.stats.iterations} iterations, {res.stats.wall_time_s:.1f} s, {res.stats.status}")
    print(f"  grid   J = {res.objective_grid_best:.6g}  {res.n_simulations_grid} simulations "
          f"({res.n_grid_points} points, {grid} per axis), {res.wall_time_grid_s:.1f} s")
    if hit:
        print(f"  IPOPT below the grid's best after {hit} simulations: "
              f"{res.n_simulations_grid / hit:.1f}x fewer than the grid")
    else:
        print("  IPOPT never got below the grid's best")
    return {**s, "bench_wall_time_s": wall}


#: (mode, solver) pairs benchmarked; IPOPT to convergence is the robust reference.
MPC_SOLVERS = (("rti", "qrqp"), ("rti", "osqp"), ("rti", "hpipm"), ("full", "ipopt"),
               ("full", "fatrop"), ("full", "hpipm"))


def bench_mpc(quick: bool) -> list[dict]:
    """NMPC in the loop (gearctl.optimal.nmpc) at steady speed after the thesis run-up, case 1.

    Per-sample solve time (wall, mean and p99) with the computation time ignored, so every
    solver sees the same trajectory; the note says at which Ts each would be real time (p99 < Ts:
    the solve time barely depends on Ts at a fixed horizon N).
    """
    from gearctl.errors import SolverError
    from gearctl.optimal.nmpc import simulate_nmpc
    from gearctl.sim.cases import scenario

    # from 3.99 s: 10 ms to settle, then the laws' steady window from 4 s (its first 10 ms)
    t0, window = 3.99, (0.012 if quick else 0.02)
    cfg = scenario(case=1, controller="gear", t_end=t0 + window, dt=1e-6)
    out = []
    for mode, solver in MPC_SOLVERS:
        try:
            res = simulate_nmpc(cfg, Ts=1e-4, horizon=10, harmonics=5, mode=mode, solver=solver,
                                t_start=t0, quiet=True, max_failed=1.0)
        except (SolverError, RuntimeError) as exc:
            print(f"NMPC {mode:>4} {solver:>6}: not usable: {str(exc).splitlines()[-1][:300]}")
            out.append({"mode": mode, "solver": solver, "error": str(exc)[-500:]})
            continue
        s = res.summary()
        sts = sorted(set(res.statuses))
        print(f"NMPC {mode:>4} {solver:>6}: Ts 0.1 ms, N 10, {s['n_samples']} samples, "
              f"{s['n_failed_solves']} failed ({', '.join(sts)[:80]}): solve mean "
              f"{s['solve_time_mean_s'] * 1e3:.2f} ms, p99 {s['solve_time_p99_s'] * 1e3:.2f} ms "
              f"(CPU {s['solve_cpu_time_mean_s'] * 1e3:.2f} / {s['solve_cpu_time_p99_s'] * 1e3:.2f} ms) "
              f"(real time on an idle core from Ts ~ {s['solve_cpu_time_p99_s'] * 1e3:.1f} ms, the CPU "
              f"p99); ripple RMS "
              f"{s['gear_speed_ripple_rms_rad_per_s']:.4g} rad/s, torque RMS "
              f"{s['rms_input_torque_N_m']:.4g} N*m")
        out.append({"mode": mode, "solver_kind": solver, "statuses": sts, **s})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small problems (smoke test)")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers to this file")
    ap.add_argument("--only", choices=("gains", "mpc"), default=None, help="one part only")
    args = ap.parse_args()
    gains = bench_gains(args.quick) if args.only != "mpc" else {}
    mpc = bench_mpc(args.quick) if args.only != "gains" else []
    if args.json:
        from gearctl._io import atomic_write_json

        atomic_write_json(args.json, {"gains": gains, "mpc": mpc})
    else:
        sys.stdout.write(json.dumps({"gains_objective": gains.get("objective"),
                                     "grid_objective": gains.get("objective_grid_best")}) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
