"""``gearctl sweep``: grids or Monte Carlo over any configuration value, locally or on Dask."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gearctl.cli._common import Quantity, add_common_arguments, print_json, unit_help


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="sweep configuration values (grid or Monte Carlo) on processes or Dask",
        description="Evaluate a metric (a closed-loop simulation, or stiffness/geometry metrics) "
        "at every point of a grid or a Monte Carlo sample over configuration keys. Axes: "
        "key=a:b:n (n values from a to b), key=v1,v2,... (a list), key=name-1..10 (numbered "
        "names), key~uniform(a,b) or key~normal(mean,std) (random; --samples draws). Example: "
        "gearctl sweep controller.stiffness_scale=0.9:1.1:8 load.torque=18,20,22,24 "
        "simulation.cases=1 controller.laws=gear --quick. Results: DIR/results.csv (one row per "
        "point, case and controller, with the point's whole config); re-running resumes.")
    p.add_argument("axes", nargs="+", metavar="AXIS",
                   help="key=values or key~distribution; the first argument may be a CONFIG.toml "
                   "or shipped example name (case1, ...) to start from")
    p.add_argument("--metric", default="simulate", choices=("simulate", "stiffness", "geometry"),
                   help="what each point computes (default simulate)")
    p.add_argument("--out", default="gearctl-sweep", help="output directory (default gearctl-sweep)")
    p.add_argument("--executor", default="processes", choices=("processes", "serial", "batched", "dask"),
                   help="where points run (default: local processes; batched: the points' runs of "
                   "one structure in one compiled call, --workers threads, docs/running.md)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes, or threads of --executor batched (default: CPU count; 2)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address for --executor dask, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--connect-timeout", type=Quantity("time", "--connect-timeout"), default=5.0,
                   help=unit_help("time", "longest wait for the Dask scheduler to answer, in (0, 3600] "
                                  "(default 5 s: no answer within it is a one-line error)"))
    p.add_argument("--worker-timeout", type=Quantity("time", "--worker-timeout"), default=60.0,
                   help=unit_help("time", "give up when the Dask scheduler has had no worker this long "
                                  "(default 60 s)"))
    p.add_argument("--samples", type=int, default=0, help="Monte Carlo draws per grid point")
    p.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo draws")
    p.add_argument("--quick", action="store_true", help="the short horizons of 'gearctl run --quick'")
    p.add_argument("--no-resume", action="store_true", help="recompute points already in DIR")
    p.add_argument("--retry-failed", action="store_true", help="recompute points recorded as failed")
    add_common_arguments(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from gearctl.config import load_config
    from gearctl.errors import InputError
    from gearctl.sweep import _check_timeout, make_executor, parse_axis, run_sweep

    specs = list(args.axes)
    config_arg = None
    if specs and "=" not in specs[0] and "~" not in specs[0]:
        config_arg = specs.pop(0)
    if not specs:
        raise InputError("give at least one sweep axis, e.g. 'load.torque=18,20,22'")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise InputError(f"'--workers' must be in [1, 1024] (got {args.workers})")
    if not args.out.strip():
        raise InputError("'--out' must name a directory (got an empty string)")
    if args.executor == "dask":
        _check_timeout("--connect-timeout", args.connect_timeout)
        _check_timeout("--worker-timeout", args.worker_timeout, maximum=86400.0)
    _check_samples_seed_cli(args.samples, args.seed)
    base = load_config(config_arg)
    if args.quick:
        base = base.quick()
    axes = [parse_axis(s) for s in specs]
    executor, close = make_executor(args.executor, workers=args.workers, scheduler=args.scheduler,
                                    timeout=args.connect_timeout)
    try:
        result = run_sweep(base, axes, metric=args.metric, executor=executor, out_dir=Path(args.out),
                           samples=args.samples, seed=args.seed, resume=not args.no_resume,
                           retry_failed=args.retry_failed, worker_timeout=args.worker_timeout)
    finally:
        close()
    summary = result.summary()
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(f"{summary['points']} points ({summary['computed_points']} computed, "
                         f"{summary['skipped_points']} resumed, {summary['failed_points']} failed) "
                         f"-> {result.path}\n")
        for row in result.rows:
            if row.get("status") != "ok":
                sys.stdout.write(f"  point {row['point']}: {row['error']}\n")
    return 0 if result.n_failed == 0 else 1


def _check_samples_seed_cli(samples: int, seed: int) -> None:
    from gearctl.errors import InputError
    from gearctl.sweep import MAX_SAMPLES, MAX_SEED

    if not 0 <= samples <= MAX_SAMPLES:
        raise InputError(f"'--samples' must be in [0, {MAX_SAMPLES}] (got {samples})")
    if not 0 <= seed <= MAX_SEED:
        raise InputError(f"'--seed' must be in [0, {MAX_SEED}] (got {seed})")
