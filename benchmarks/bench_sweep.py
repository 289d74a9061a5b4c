"""The same 32-point robustness sweep serially, on local processes, batched and on a local Dask cluster.

The sweep: controller stiffness scale 0.9..1.1 (8 values) x load torque 18, 20, 22, 24 N*m, case 1,
the output-shaft (gear) law, each point a compiled closed-loop simulation of 4 s at dt = 2 us
(2 million RK4 steps). A warm-up pass fills the compiled-code cache first (its time is the cold
cost: one gcc compile per distinct closed loop); the executors are then timed on the warm cache,
worker start-up (spawning, imports, loading the compiled code) included. ``--cold`` also times
each executor from an empty cache. ``batched`` integrates the 32 runs (one structure: the scale
and the load level are runtime numbers, gearctl.sim.shared) in one compiled call per chunk on
``--workers`` threads (gearctl.sim.batch).

    python benchmarks/bench_sweep.py            # 4 s horizon per point at dt 2 us
    python benchmarks/bench_sweep.py --quick    # 0.05 s horizon per point, warm cache only
    python benchmarks/bench_sweep.py --t-end 1s # a shorter horizon at dt 2 us
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short horizon per point (smoke test)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--t-end", default=None, help="horizon per point (default 4s; --quick 0.05s)")
    parser.add_argument("--cold", action="store_true",
                        help="also time every executor from an empty compiled-code cache")
    args = parser.parse_args()
    os.environ["GEARCTL_QUIET"] = "1"
    warnings.simplefilter("ignore")

    from gearctl.config import RunConfig, apply_overrides
    from gearctl.sweep import make_executor, run_sweep

    t_end, dt = ("0.05s", "1e-5s") if args.quick else ("4s", "2e-6s")
    t_end = args.t_end or t_end
    base = apply_overrides(RunConfig(), {"integrator.t_end": t_end, "integrator.dt": dt,
                                         "integrator.method": "rk4",  # the batched path is RK4's
                                         "integrator.output_rate": "1kHz", "simulation.cases": "1",
                                         "controller.laws": "gear"})
    axes = ["controller.stiffness_scale=0.9:1.1:8", "load.torque=18,20,22,24"]
    print(f"32-point robustness sweep, {t_end} per point (dt {dt}), gear law, case 1; "
          f"{args.workers} workers")
    with tempfile.TemporaryDirectory() as tmp:
        kinds = ("serial", "processes", "batched", "dask")
        runs = [("warm", kind) for kind in kinds]
        if args.cold:
            runs = [("cold", kind) for kind in kinds] + runs
        warm_cache = f"{tmp}/cache-warm"
        os.environ["GEARCTL_CACHE_DIR"] = warm_cache
        t0 = time.perf_counter()
        ex, close = make_executor("processes", workers=args.workers)
        try:
            run_sweep(base, axes, metric="simulate", executor=ex, out_dir=f"{tmp}/warm-up")
        finally:
            close()
        print(f"warm-up (fills the compiled-code cache for all 32 points): {time.perf_counter() - t0:.2f} s")
        timings: dict[tuple[str, str], float] = {}
        tables = {}
        for cache, kind in runs:
            # cold: an empty cache, so every point's closed loop is compiled (gcc) inside the timing
            os.environ["GEARCTL_CACHE_DIR"] = warm_cache if cache == "warm" else f"{tmp}/cache-{kind}"
            cluster = None
            t0 = time.perf_counter()
            if kind == "dask":
                from distributed import LocalCluster

                cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
                ex, close = make_executor("dask", scheduler=cluster.scheduler_address, timeout=30)
            else:
                ex, close = make_executor(kind, workers=args.workers)
            try:
                res = run_sweep(base, axes, metric="simulate", executor=ex, out_dir=f"{tmp}/{cache}-{kind}")
            finally:
                close()
                if cluster is not None:
                    cluster.close()
            timings[(cache, kind)] = time.perf_counter() - t0
            tables[(cache, kind)] = res.rows
            assert res.n_failed == 0, [r["error"] for r in res.rows if r["status"] != "ok"]
            print(f"{cache} cache, {kind:>9}: {timings[(cache, kind)]:7.2f} s  ({len(res.rows)} rows)")
    key = "gear_speed_ripple_p2p_rad_per_s"
    ref = [r[key] for r in tables[("warm", "serial")]]
    for cache in ("cold", "warm"):
        if (cache, "serial") not in timings:
            continue
        for kind in ("processes", "batched", "dask"):
            same = [r[key] for r in tables[(cache, kind)]] == ref
            print(f"{cache} cache: speed-up {kind:>9} vs serial: "
                  f"{timings[(cache, 'serial')] / timings[(cache, kind)]:.2f}x "
                  f"(results identical to serial: {same})")
        print(f"{cache} cache: batched vs processes: "
              f"{timings[(cache, 'processes')] / timings[(cache, 'batched')]:.2f}x")


if __name__ == "__main__":
    main()
