"""Parameter sweeps over any configuration value, on any ``concurrent.futures`` executor.

A sweep is a base :class:`~gearctl.config.RunConfig` plus *axes*: dotted config keys with a grid
of values (``load.torque=18,20,22``, ``controller.stiffness_scale=0.9:1.1:5``,
``pair=table-4.2-case-1..10``) or a random distribution for Monte Carlo
(``controller.stiffness_scale~normal(1,0.05)`` with ``samples``). Every point is a full config;
a *metric function* turns it into one or more result rows (``simulate``: a closed-loop
simulation per load case and controller; ``stiffness`` and ``geometry``: cheap design metrics).

Points run serially (in this process), on local processes (default; :class:`LocalProcesses`,
:func:`gearctl._pool.run_tasks`: a dead worker fails only its point, workers die with the
parent) or on any executor with the ``concurrent.futures`` interface, e.g. a Dask cluster
(``distributed.Client(address).get_executor()``). The results are one tidy table -- a row per
point (and case/controller), with the point's whole config in dotted-key columns, its status and
error -- written atomically after every finished point to ``results.csv`` (and
``results.parquet`` when pyarrow is importable), so an interruption loses at most the points
that were running; a point interrupted mid-way is never recorded. Re-running with the same
output directory skips the points already there (keyed by a hash of the point's config, the
metric and gearctl's version); another sweep of the same metric merges into it.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import io
import itertools
import json
import math
import os
import re
import time
import traceback
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gearctl._cache import cache_key
from gearctl._interrupt import raise_if_pending
from gearctl._io import atomic_write_bytes, atomic_write_json, atomic_write_text, to_jsonable
from gearctl._progress import progress
from gearctl.config import RunConfig, apply_overrides, config_to_dict, flatten_config
from gearctl.errors import InputError, MissingDependencyError

__all__ = [
    "METRICS",
    "Axis",
    "LocalProcesses",
    "RandomAxis",
    "SerialExecutor",
    "SweepResult",
    "dask_executor",
    "evaluate_point",
    "make_executor",
    "parse_axis",
    "read_results",
    "run_sweep",
    "sweep_points",
]

#: Most points one sweep may have (grid points x samples) [-].
MAX_POINTS = 100_000
#: Most Monte Carlo draws per grid point [-].
MAX_SAMPLES = 100_000
#: Seeds are 0 <= seed <= MAX_SEED (numpy's 32-bit seed range; negative seeds are refused) [-].
MAX_SEED = 2**32 - 1

_NUMBER_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_RANGE = re.compile(r"^(.*?)(\d+)\.\.(\d+)$")
_RANDOM = re.compile(r"^\s*(uniform|normal)\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*$")


@dataclass(frozen=True)
class Axis:
    """A grid axis: config key ``key`` takes each of ``values`` (strings with units or numbers)."""

    key: str
    values: tuple

    def __post_init__(self) -> None:
        if not self.values:
            raise InputError(f"sweep axis '{self.key}' has no values")


@dataclass(frozen=True)
class RandomAxis:
    """A Monte Carlo axis: ``key`` drawn from ``uniform(a, b)`` or ``normal(a=mean, b=std)``.

    ``unit`` is appended to every draw (the unit of ``a`` and ``b`` in the spec).
    """

    key: str
    distribution: str
    a: float
    b: float
    unit: str = ""

    def draw(self, rng: np.random.Generator, n: int) -> list[Any]:
        if self.distribution == "uniform":
            x = rng.uniform(self.a, self.b, n)
        else:
            x = rng.normal(self.a, self.b, n)
        return [f"{v!r}{self.unit}" if self.unit else float(v) for v in x]


def _split_number(text: str, key: str) -> tuple[float, str]:
    m = _NUMBER_UNIT.match(text)
    if not m:
        raise InputError(f"sweep axis '{key}': {text!r} is not a number with an optional unit")
    x = float(m.group(1))
    if not math.isfinite(x):
        raise InputError(f"sweep axis '{key}': {text!r} is not a finite number")
    return x, m.group(2)


def parse_axis(spec: str) -> Axis | RandomAxis:
    """Parse one axis specification.

    ``key=a:b:n``
        ``n`` values from ``a`` to ``b`` (both ends included), e.g. ``load.torque=18:22:5`` or
        ``integrator.t_end=0.5s:2s:4`` (units of both ends must agree).
    ``key=v1,v2,...``
        the listed values, e.g. ``controller.laws=pinion,gear`` is *one* value per item.
    ``key=name-1..10``
        a numbered range of names, e.g. ``pair=table-4.2-case-1..10``.
    ``key~uniform(a,b)`` / ``key~normal(mean,std)``
        a random axis (Monte Carlo; the number of draws is ``samples`` of :func:`sweep_points`).
    """
    if not isinstance(spec, str):
        raise InputError(f"sweep axis must be a string like 'load.torque=18,20,22' (got {spec!r})")
    if "~" in spec and ("=" not in spec or spec.index("~") < spec.index("=")):
        key, _, dist = spec.partition("~")
        key = key.strip()
        m = _RANDOM.match(dist)
        if not key or not m:
            raise InputError(f"sweep axis {spec!r}: expected key~uniform(a,b) or key~normal(mean,std)")
        (a, ua), (b, ub) = _split_number(m.group(2), key), _split_number(m.group(3), key)
        if ua != ub and ua and ub:
            raise InputError(f"sweep axis {spec!r}: both parameters need the same unit ({ua!r} vs {ub!r})")
        if m.group(1) == "uniform" and not a < b:
            raise InputError(f"sweep axis {spec!r}: uniform(a, b) needs a < b")
        if m.group(1) == "normal" and not b > 0:
            raise InputError(f"sweep axis {spec!r}: normal(mean, std) needs std > 0")
        spread = (b - a) if m.group(1) == "uniform" else 40.0 * b
        if not math.isfinite(spread) or not math.isfinite(abs(a) + spread):
            raise InputError(f"sweep axis {spec!r}: the range overflows a float; parameters must "
                             "stay within about 1e300")
        return RandomAxis(key, m.group(1), a, b, ua or ub)
    key, sep, values = spec.partition("=")
    key, values = key.strip(), values.strip()
    if not sep or not key or not values:
        raise InputError(f"sweep axis {spec!r}: expected key=values, e.g. 'load.torque=18,20,22', "
                         "'controller.kp=20:60:5', 'pair=table-4.2-case-1..10'")
    parts = values.split(":")
    if len(parts) == 3 and "," not in values:
        (a, ua), (b, ub) = _split_number(parts[0], key), _split_number(parts[1], key)
        try:
            n = int(parts[2])
        except ValueError:
            raise InputError(f"sweep axis {spec!r}: the count in a:b:n must be an integer") from None
        if not 1 <= n <= MAX_POINTS:
            raise InputError(f"sweep axis {spec!r}: the count n must be in [1, {MAX_POINTS}] "
                             f"(got {n})")
        if ua != ub and ua and ub:
            raise InputError(f"sweep axis {spec!r}: both ends need the same unit ({ua!r} vs {ub!r})")
        unit = ua or ub
        grid = np.linspace(a, b, n)
        return Axis(key, tuple(f"{v!r}{unit}" if unit else float(v) for v in grid.tolist()))
    m = _RANGE.match(values)
    if m and "," not in values:
        lo, hi = int(m.group(2)), int(m.group(3))
        if hi < lo:
            raise InputError(f"sweep axis {spec!r}: the range {lo}..{hi} is empty")
        if hi - lo + 1 > MAX_POINTS:
            raise InputError(f"sweep axis {spec!r}: at most {MAX_POINTS} names (got {hi - lo + 1})")
        return Axis(key, tuple(f"{m.group(1)}{i}" for i in range(lo, hi + 1)))
    items = [v.strip() for v in values.split(",")]
    if any(not v for v in items):
        raise InputError(f"sweep axis {spec!r}: empty value in the list")
    return Axis(key, tuple(items))


def sweep_points(base: RunConfig, axes: Sequence[Axis | RandomAxis], samples: int = 0,
                 seed: int = 0) -> list[tuple[dict[str, Any], RunConfig]]:
    """All points of a sweep as ``(overrides, config)`` pairs, validated up front.

    Grid axes form a Cartesian product; random axes add ``samples`` seeded draws per grid point
    (``samples`` must be >= 1 when there is a random axis).

    Raises
    ------
    InputError
        If a key is unknown or a value is invalid for it (the message names the point).
    """
    grid = [a for a in axes if isinstance(a, Axis)]
    rand = [a for a in axes if isinstance(a, RandomAxis)]
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise InputError(f"sweep axes name a key twice: {keys}")
    samples, seed = _check_samples_seed(samples, seed)
    if rand and samples < 1:
        raise InputError("'samples' must be >= 1 when an axis is random (got 0)")
    n_points = math.prod(len(a.values) for a in grid) * (samples if rand else 1)
    if n_points > MAX_POINTS:
        raise InputError(f"the sweep has {n_points} points; at most {MAX_POINTS} are allowed "
                         "(split it into several sweeps into the same output directory)")
    rng = np.random.default_rng(seed)
    points: list[tuple[dict[str, Any], RunConfig]] = []
    for combo in itertools.product(*(a.values for a in grid)):
        fixed = dict(zip((a.key for a in grid), combo))
        draws = [a.draw(rng, samples) for a in rand]
        for i in range(samples if rand else 1):
            overrides = dict(fixed)
            for a, d in zip(rand, draws):
                overrides[a.key] = d[i]
            try:
                cfg = apply_overrides(base, overrides)
            except InputError as exc:
                raise InputError(f"sweep point {overrides}: {exc}") from None
            points.append((overrides, cfg))
    return points


def _check_samples_seed(samples: Any, seed: Any) -> tuple[int, int]:
    """Validated (samples, seed) (issue 13.13)."""
    from gearctl._validate import check_int

    samples = check_int("samples", samples, minimum=0)
    if samples > MAX_SAMPLES:
        raise InputError(f"'samples' must be in [0, {MAX_SAMPLES}] (got {samples})")
    seed = check_int("seed", seed, minimum=0)
    if seed > MAX_SEED:
        raise InputError(f"'seed' must be in [0, {MAX_SEED}] (got {seed})")
    return samples, seed


# ---------------------------------------------------------------------------------------------
# metric functions (top level, so that a spawned process or a Dask worker can import them)
# ---------------------------------------------------------------------------------------------
def _metric_geometry(cfg: RunConfig) -> list[dict[str, Any]]:
    pair = cfg.gear_pair()
    return [{"contact_ratio": pair.contact_ratio, "gear_ratio": pair.gear_ratio,
             "center_distance_m": pair.center_distance, "mesh_period_rad": pair.mesh_period,
             "pinion_mass_kg": pair.pinion.mass, "gear_mass_kg": pair.gear.mass,
             "pinion_inertia_kg_m2": pair.pinion.polar_moment_of_inertia,
             "gear_inertia_kg_m2": pair.gear.polar_moment_of_inertia}]


def _metric_stiffness(cfg: RunConfig) -> list[dict[str, Any]]:
    from gearctl.stiffness import mesh_stiffness

    pair = cfg.gear_pair()
    rows = []
    for model in cfg.stiffness.models:
        if model == "fe" and cfg.stiffness.fe == "no":
            continue
        row: dict[str, Any] = {"model": model, "contact_ratio": pair.contact_ratio}
        try:
            ms = mesh_stiffness(pair, model=model, n_points=cfg.stiffness.n_points)
        except Exception as exc:  # one model failing must not lose the others of this point
            rows.append({**row, "status": "error", "error": f"{type(exc).__name__}: {exc}"})
            continue
        for name in ("mean", "min", "max", "k_single", "k_double"):
            with contextlib.suppress(Exception):
                key = name if name.startswith("k_") else f"k_{name}"
                row[f"{key}_N_per_m"] = float(getattr(ms, name))
        rows.append(row)
    return rows


def _metric_simulate(cfg: RunConfig) -> list[dict[str, Any]]:
    from gearctl.errors import Interrupted
    from gearctl.pipeline import simulate_case

    rows = []
    for case in cfg.simulation.cases:
        for law in cfg.controller.laws:
            result = simulate_case(cfg, case, law)
            if result.info.get("interrupted"):  # a truncated run is never a result (issue 13.1)
                raise Interrupted("simulation interrupted")
            row: dict[str, Any] = {"case": case, "controller": law}
            row.update(_scalar_items(result.summary()))
            rows.append(row)
    return rows


def _scalar_items(summary: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, (bool, int, float, str, np.floating, np.integer)) or value is None:
            out[key] = value.item() if isinstance(value, np.generic) else value
    return out


#: Metric functions by name: config -> list of row dicts.
METRICS: dict[str, Callable[[RunConfig], list[dict[str, Any]]]] = {
    "simulate": _metric_simulate,
    "stiffness": _metric_stiffness,
    "geometry": _metric_geometry,
}


def evaluate_point(cfg: RunConfig, metric: str | Callable) -> dict[str, Any]:
    """Evaluate one sweep point (runs in a worker process or on a Dask worker).

    Never raises for a failing point: the error is returned as ``status="error"``.

    Returns
    -------
    dict
        ``status`` ("ok" or "error"), ``error`` (message), ``rows`` (list of metric dicts),
        ``wall_time_s``.
    """
    os.environ.setdefault("GEARCTL_QUIET", "1")
    start = time.perf_counter()
    fn = METRICS[metric] if isinstance(metric, str) else metric
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            rows = fn(cfg)
        status, error = "ok", ""
        notes = "; ".join(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
        if notes:
            rows = [{**r, "warnings": notes} for r in rows]
    except KeyboardInterrupt:  # Ctrl-C (errors.Interrupted too): never a failed point
        raise
    except Exception as exc:
        from gearctl._pool import caused_by_interrupt

        if caused_by_interrupt(exc):  # Ctrl-C inside CasADi's C code surfaces as SystemError
            raise KeyboardInterrupt("interrupted") from exc
        rows, status = [], "error"
        error = f"{type(exc).__name__}: {exc}"
        if not str(exc):
            error += " " + traceback.format_exc(limit=3).replace("\n", " | ")
    return {"status": status, "error": error, "rows": rows,
            "wall_time_s": time.perf_counter() - start}


# ---------------------------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------------------------
class SerialExecutor(cf.Executor):
    """A ``concurrent.futures`` executor that runs each call at submission, in this process."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            future.set_exception(exc)
        return future


class LocalProcesses:
    """Run points on local worker processes through :func:`gearctl._pool.run_tasks`.

    A worker that dies (kill -9, out of memory) fails only the point it was running; it is
    replaced and the sweep goes on. Workers die with the parent and ignore Ctrl-C.

    Parameters
    ----------
    workers : int
        Number of processes (>= 1).
    """

    def __init__(self, workers: int):
        from gearctl._validate import check_int

        self.workers = check_int("workers", workers, minimum=1, maximum=1024)

    def shutdown(self, wait: bool = True, **kwargs: Any) -> None:  # same call as an Executor's
        """Nothing to release: the pool lives only while :func:`run_sweep` runs."""


class Batched:
    """Run the points of a ``simulate`` sweep as batched scenarios (:mod:`gearctl.sim.batch`).

    The points' closed-loop runs are grouped by structure (the law, plant and load shape; gains,
    dampings, stiffness scale and load level are runtime numbers, :mod:`gearctl.sim.shared`) and
    integrated ``batch`` points at a time in one compiled call per chunk on ``threads`` threads.
    A diverged run fails only its point. Ctrl-C keeps the batches that finished (a batch is
    finished or not). RK4 only; other integrators and unsupported plants run one by one.

    Parameters
    ----------
    threads : int
        Threads of the compiled call (>= 1).
    batch : int
        Points per batch (>= 1): the unit that is kept on Ctrl-C and written to results.csv.
    """

    def __init__(self, threads: int = 2, batch: int = 64):
        from gearctl._validate import check_int

        self.threads = check_int("threads", threads, minimum=1, maximum=64)
        self.batch = check_int("batch", batch, minimum=1, maximum=MAX_POINTS)

    def shutdown(self, wait: bool = True, **kwargs: Any) -> None:
        """Nothing to release."""


def _batched_outcomes(todo: list[tuple], metric: Any, ex: Batched) -> Iterable[tuple[tuple, dict[str, Any]]]:
    """(task, outcome) of every point of ``todo``, ``ex.batch`` points per batch."""
    from gearctl.errors import DivergenceError
    from gearctl.run.simulation import scenario_for
    from gearctl.sim.batch import simulate_batch

    if metric != "simulate":
        raise InputError(f"the batched executor runs the 'simulate' metric only (got {metric!r})")
    adaptive = sum(cfg.integrator.method != "rk4" for (_, _, _, cfg) in todo)
    if adaptive:
        from gearctl._progress import say

        say(f"sweep: the batched executor batches RK4 scenarios only; {adaptive} point(s) with "
            "integrator.method 'auto' (the default) run one after another in this process -- use "
            "--executor processes for them, or integrator.method = 'rk4'")
    for b0 in range(0, len(todo), ex.batch):
        tasks = todo[b0:b0 + ex.batch]
        start = time.perf_counter()
        runs: list[tuple[int, int, str]] = []  # (task index, case, law)
        configs, errors = [], {}
        for j, (_, _, _, cfg) in enumerate(tasks):
            for case in cfg.simulation.cases:
                for law in cfg.controller.laws:
                    try:
                        configs.append(scenario_for(cfg, case, law))
                        runs.append((j, case, law))
                    except Exception as exc:
                        errors.setdefault(j, f"{type(exc).__name__}: {exc}")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results = simulate_batch(configs, threads=ex.threads, desc="sweep (batched)")
        notes = "; ".join(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
        rows: dict[int, list[dict[str, Any]]] = {}
        for (j, case, law), res in zip(runs, results):
            if isinstance(res, DivergenceError):
                errors.setdefault(j, f"{type(res).__name__}: {res}")
                continue
            row: dict[str, Any] = {"case": case, "controller": law}
            row.update(_scalar_items(res.summary()))
            if notes:
                row["warnings"] = notes
            rows.setdefault(j, []).append(row)
        per_point = (time.perf_counter() - start) / max(1, len(tasks))
        for j, task in enumerate(tasks):
            if j in errors:
                yield task, {"status": "error", "error": errors[j], "rows": [], "wall_time_s": per_point}
            else:
                yield task, {"status": "ok", "error": "", "rows": rows.get(j, []), "wall_time_s": per_point}


def _check_timeout(name: str, value: Any, maximum: float = 3600.0) -> float:
    from gearctl._validate import check_finite

    x = check_finite(name, value, "s")
    if not 0 < x <= maximum:
        raise InputError(f"'{name}' must be in (0, {maximum:g}] s (got {x!r})")
    return x


def dask_executor(address: str, timeout: float = 5.0):
    """Connect to the Dask scheduler at ``address`` and return ``(client, executor)``.

    The whole connection, handshake included, is bounded by ``timeout``: a server that accepts
    the connection but never speaks Dask's protocol gives a one-line error, and nothing is
    printed afterwards.

    Raises
    ------
    MissingDependencyError
        If ``distributed`` is not installed.
    InputError
        If ``timeout`` is not in (0, 3600] s, or the scheduler cannot be reached within it.
    """
    timeout = _check_timeout("connect_timeout", timeout)
    if not isinstance(address, str) or not address.strip():
        raise InputError(f"'scheduler' must be an address such as tcp://host:8786 (got {address!r})")
    try:
        from distributed import Client
    except ImportError:
        raise MissingDependencyError("the Dask executor needs 'distributed' "
                                     "(pip install 'gearctl[dask]')") from None
    import logging
    import threading

    # Client() bounds the TCP connect by ``timeout`` but not the handshake: a server that accepts
    # the connection without speaking Dask's protocol can stall it for minutes, or send bytes
    # that make it fail oddly. Connect in a daemon thread and give up after ``timeout``; a client
    # that arrives late is closed quietly (no Client.__del__ traceback at exit).
    box: dict[str, object] = {}
    gave_up = threading.Event()

    def connect() -> None:
        try:
            # Client's own (connect) timeout expires first, so an unreachable address says so
            client = Client(address, timeout=f"{0.8 * timeout}s", set_as_default=False)
        except BaseException as exc:  # any failure to talk to the scheduler is reported below
            box["error"] = f"{type(exc).__name__}: {str(exc)[:200]}"
            _defuse_client(exc, Client)
            del exc
            return
        if gave_up.is_set():
            with contextlib.suppress(BaseException):
                client.close(timeout=1)
        else:
            box["client"] = client

    quiet_loggers = [logging.getLogger(n) for n in ("distributed.client", "distributed.comm",
                                                    "distributed.core", "tornado.application")]
    levels = [lg.level for lg in quiet_loggers]
    for lg in quiet_loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        worker = threading.Thread(target=connect, name="gearctl-dask-connect", daemon=True)
        worker.start()
        worker.join(timeout)
        if worker.is_alive():
            gave_up.set()
            raise InputError(f"no Dask scheduler answered at {address!r} within {timeout:g} s "
                             "(nothing listens there, or it does not speak Dask's protocol)")
    finally:
        for lg, level in zip(quiet_loggers, levels):
            lg.setLevel(level)
    if "error" in box:
        raise InputError(f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s "
                         f"({box['error']})") from None
    client = box["client"]
    return client, client.get_executor()


def _defuse_client(exc: BaseException, client_cls: type) -> None:
    """Mark the half-built Client of a failed connection closed.

    Otherwise its ``__del__`` tries to close it at interpreter exit, stalls for twice the connect
    timeout and prints a traceback after the one-line error (issue 13.17).
    """
    tb = exc.__traceback__
    while tb is not None:
        obj = tb.tb_frame.f_locals.get("self")
        if isinstance(obj, client_cls):
            with contextlib.suppress(BaseException):
                obj._loop_runner.stop()
            with contextlib.suppress(BaseException):
                obj.status = "closed"
            return
        tb = tb.tb_next


def make_executor(kind: str = "processes", workers: int | None = None,
                  scheduler: str | None = None, timeout: float = 5.0):
    """Build an executor: ``serial``, ``processes`` (:class:`LocalProcesses`), ``batched``
    (:class:`Batched`, ``workers`` = its threads) or ``dask``.

    Returns
    -------
    (executor, closer)
        ``closer()`` releases it (closes the Dask client).
    """
    if kind == "serial":
        ex = SerialExecutor()
        return ex, ex.shutdown
    if kind == "processes":
        n = workers or max(1, os.cpu_count() or 1)
        lp = LocalProcesses(n)
        return lp, lp.shutdown
    if kind == "batched":
        bx = Batched(threads=workers or 2)
        return bx, bx.shutdown
    if kind == "dask":
        if not scheduler:
            raise InputError("'--executor dask' needs '--scheduler ADDRESS' (e.g. tcp://host:8786)")
        client, ex = dask_executor(scheduler, timeout)

        def close() -> None:
            with contextlib.suppress(Exception):
                client.close(timeout=2)

        return ex, close
    raise InputError(f"'executor' must be one of 'serial', 'processes', 'batched', 'dask' (got {kind!r})")


# ---------------------------------------------------------------------------------------------
# results table
# ---------------------------------------------------------------------------------------------
_FIRST = ["point", "point_hash", "status", "error", "point_wall_time_s", "gearctl_version"]
#: Columns read back as text, never as numbers (a hash such as 0389068099185861 stays a hash).
_TEXT_COLUMNS = frozenset({"point_hash", "status", "error", "warnings", "gearctl_version", "controller"})
_HASH = re.compile(r"^[0-9a-f]{16}$")


@dataclass
class SweepResult:
    """The tidy table of a sweep: one dict per row, and where it was written.

    Attributes
    ----------
    rows : list of dict
        Columns ``point``, ``point_hash``, ``status``, ``error``, ``point_wall_time_s``, the swept
        keys, the metric columns, and the point's whole config (dotted keys).
    path : Path or None
        The CSV file.
    skipped : int
        Points found already done in the output directory (resumed).
    computed : int
        Points evaluated in this call.
    """

    rows: list[dict[str, Any]] = field(default_factory=list)
    path: Path | None = None
    skipped: int = 0
    computed: int = 0
    axes: list[str] = field(default_factory=list)

    @property
    def n_failed(self) -> int:
        """Points with at least one failed row."""
        return len({r["point_hash"] for r in self.rows if r.get("status") != "ok"})

    def columns(self) -> list[str]:
        return _columns(self.rows, self.axes)

    def column(self, name: str) -> list[Any]:
        return [r.get(name) for r in self.rows]

    def to_csv(self, path: str | os.PathLike) -> Path:
        return atomic_write_text(path, _csv_text(self.rows, self.axes))

    def summary(self) -> dict[str, Any]:
        return {"rows": len(self.rows), "points": len({r["point_hash"] for r in self.rows}),
                "failed_points": self.n_failed, "computed_points": self.computed,
                "skipped_points": self.skipped, "axes": self.axes,
                "path": str(self.path) if self.path else None}


def _columns(rows: Iterable[dict[str, Any]], axes: Sequence[str]) -> list[str]:
    cols = list(_FIRST) + [a for a in axes if a not in _FIRST]
    config_cols: list[str] = []
    seen = set(cols)
    for r in rows:
        for k in r:
            if k in seen:
                continue
            seen.add(k)
            (config_cols if k.startswith("config.") else cols).append(k)
    return cols + config_cols


def _csv_text(rows: list[dict[str, Any]], axes: Sequence[str]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=_columns(rows, axes), extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return buf.getvalue()


def _parse_cell(text: str) -> Any:
    if text == "":
        return None
    try:
        if re.fullmatch(r"[-+]?\d+", text):
            return int(text)
        x = float(text)
        return x
    except ValueError:
        return {"True": True, "False": False}.get(text, text)


def read_results(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Read a sweep's ``results.csv`` back into a list of row dicts (numbers parsed).

    ``point_hash``, ``status``, ``error``, ``warnings``, ``gearctl_version`` and ``controller``
    stay text.

    Raises
    ------
    ValueError
        If the file is not UTF-8 CSV, has no ``point_hash``/``status`` column, or a row has a
        missing cell or an empty/invalid ``point_hash`` or ``status`` (a damaged file).
    """
    with open(path, newline="", encoding="utf-8") as fh:
        try:
            reader = csv.DictReader(fh)
            fields = reader.fieldnames or []
            if "point_hash" not in fields or "status" not in fields:
                raise ValueError("no point_hash/status column")
            rows = []
            for n, row in enumerate(reader, start=2):
                if None in row or any(v is None for v in row.values()):
                    raise ValueError(f"line {n} has a wrong number of cells")
                if not _HASH.match(row["point_hash"]) or not row["status"]:
                    raise ValueError(f"line {n} has an empty or invalid point_hash/status")
                rows.append({k: (v if k in _TEXT_COLUMNS else _parse_cell(v)) for k, v in row.items()})
        except (UnicodeDecodeError, csv.Error) as exc:
            raise ValueError(f"not a UTF-8 CSV file ({exc})") from None
    return rows


def _previous_rows(out: Path) -> list[dict[str, Any]]:
    """Rows of ``out/results.csv``; a damaged file is moved aside with a warning (issue 13.18)."""
    path = out / "results.csv"
    if not path.exists():
        return []
    try:
        return read_results(path)
    except (ValueError, OSError) as exc:
        aside = path.with_name(f"results.csv.damaged-{time.strftime('%Y%m%d-%H%M%S')}")
        try:
            os.replace(path, aside)
            where = f"moved to {aside.name}"
        except OSError as exc2:
            raise InputError(f"{path} is damaged ({exc}) and cannot be moved aside "
                             f"({exc2.strerror or exc2})") from None
        warnings.warn(f"{path} is damaged ({exc}); {where}, its points are computed again",
                      RuntimeWarning, stacklevel=3)
        return []


def _write_table(out_dir: Path, rows: list[dict[str, Any]], axes: Sequence[str]) -> Path:
    path = atomic_write_text(out_dir / "results.csv", _csv_text(rows, axes))
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return path
    columns: dict[str, list[Any]] = {}
    for c in _columns(rows, axes):
        values = [r.get(c) for r in rows]
        kinds = {type(v) for v in values if v is not None}
        if len(kinds) > 1 and not kinds <= {int, float}:
            values = [None if v is None else str(v) for v in values]  # one Arrow type per column
        elif kinds == {int, float}:
            values = [None if v is None else float(v) for v in values]
        columns[c] = values
    try:
        buf = pa.BufferOutputStream()
        pq.write_table(pa.table(columns), buf)
    except (pa.ArrowException, TypeError, ValueError) as exc:  # CSV stays the reference table
        warnings.warn(f"results.parquet not written: {exc}", RuntimeWarning, stacklevel=2)
        return path
    atomic_write_bytes(out_dir / "results.parquet", buf.getvalue().to_pybytes())
    return path


def point_hash(cfg: RunConfig, metric: str) -> str:
    """Key of a sweep point: hash of its whole config, the metric and gearctl's version (16 hex digits).

    A different version of gearctl never reuses a point (issue 13.18).
    """
    from gearctl import __version__

    return cache_key({"config": config_to_dict(cfg), "metric": metric, "gearctl": __version__})[:16]


def _rows_of(index: int, key: str, overrides: dict[str, Any], cfg: RunConfig,
             outcome: dict[str, Any]) -> list[dict[str, Any]]:
    from gearctl import __version__

    base = {"point": index, "point_hash": key, "status": outcome["status"],
            "error": outcome["error"], "point_wall_time_s": outcome["wall_time_s"],
            "gearctl_version": __version__}
    flat = flatten_config(cfg)
    swept = {}
    for k, v in overrides.items():
        name = "pair.case" if k == "pair" else k
        swept[name] = flat.get(name, v)
    config_cols = {f"config.{k}": v for k, v in flat.items()}
    metric_rows = outcome["rows"] or [{}]
    return [{**base, **swept, **m, **config_cols} for m in metric_rows]


def _sweep_record(out: Path, metric: str, spec: dict[str, Any]) -> dict[str, Any]:
    """The ``sweep.json`` with this sweep added; refuses a directory that holds another metric."""
    path = out / "sweep.json"
    record: dict[str, Any] = {"metric": metric, "sweeps": []}
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
            if not isinstance(old, dict) or not isinstance(old.get("metric"), str):
                raise ValueError("no metric")
        except (OSError, ValueError) as exc:
            warnings.warn(f"{path} is unreadable ({exc}); it is rewritten", RuntimeWarning, stacklevel=3)
        else:
            if old["metric"] != metric:
                raise InputError(f"output directory {out} holds a '{old['metric']}' sweep; a "
                                 f"'{metric}' sweep cannot be merged into it (choose another output "
                                 "directory)")
            sweeps = old.get("sweeps")
            if not isinstance(sweeps, list):  # the one-sweep format of gearctl 0.1
                sweeps = [{k: v for k, v in old.items() if k != "metric"}]
            record["sweeps"] = [x for x in sweeps if isinstance(x, dict)]
    if spec not in record["sweeps"]:
        record["sweeps"].append(spec)
    return record


def run_sweep(base: RunConfig, axes: Sequence[Axis | RandomAxis | str], *,
              metric: str | Callable[[RunConfig], list[dict[str, Any]]] = "simulate",
              executor: cf.Executor | LocalProcesses | None = None,
              out_dir: str | os.PathLike | None = None, samples: int = 0, seed: int = 0,
              resume: bool = True, retry_failed: bool = False,
              worker_timeout: float = 60.0) -> SweepResult:
    """Run a sweep and return its tidy table.

    Parameters
    ----------
    base : RunConfig
        The configuration every point starts from.
    axes : sequence of Axis, RandomAxis or str
        The swept keys (strings are parsed with :func:`parse_axis`).
    metric : str or callable
        A key of :data:`METRICS`: ``simulate`` (default), ``stiffness`` or ``geometry``; or a
        top-level (importable) function ``config -> list of row dicts``.
    executor : concurrent.futures.Executor or LocalProcesses, optional
        Where points run (default: :class:`SerialExecutor`). The caller owns and shuts it down.
    out_dir : path, optional
        Directory of ``results.csv`` (rewritten atomically after every finished point) and
        ``sweep.json``. A sweep with the same metric merges into it: points already there are
        skipped (with ``resume``) and the rows of earlier sweeps are kept. A directory holding
        another metric is refused; a damaged ``results.csv`` is moved aside with a warning.
    samples, seed : int
        Monte Carlo draws per grid point for random axes (0..100000), and their seed (0..2**32-1).
    resume : bool
        Skip points whose hash is already in ``out_dir/results.csv``.
    retry_failed : bool
        With ``resume``, evaluate again the points recorded as failed.
    worker_timeout : float
        With a Dask executor: give up (one-line error, finished points kept) when the scheduler
        has had no worker for this long [s].

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C: the finished points are in ``results.csv`` (a point interrupted mid-way never is)
        and a rerun resumes.
    """
    if callable(metric):  # a top-level function config -> rows, named by its import path
        fn_name = f"{metric.__module__}.{metric.__qualname__}"
    elif metric in METRICS:
        fn_name = metric
    else:
        raise InputError(f"'metric' must be one of {', '.join(METRICS)} (got {metric!r})")
    worker_timeout = _check_timeout("worker_timeout", worker_timeout, maximum=86400.0)
    if isinstance(executor, Batched) and metric != "simulate":
        raise InputError(f"the batched executor runs the 'simulate' metric only (got {fn_name!r})")
    parsed = [parse_axis(a) if isinstance(a, str) else a for a in axes]
    if not parsed:
        raise InputError("a sweep needs at least one axis, e.g. 'load.torque=18,20,22'")
    points = sweep_points(base, parsed, samples=samples, seed=seed)
    axis_keys = [a.key if a.key != "pair" else "pair.case" for a in parsed]
    out = Path(out_dir) if out_dir is not None else None
    if out is not None and str(out_dir).strip() == "":
        raise InputError("'out_dir' must not be empty")
    keys = [point_hash(cfg, fn_name) for _, cfg in points]
    current = set(keys)
    done: dict[str, list[dict[str, Any]]] = {}
    others: list[dict[str, Any]] = []  # rows of earlier sweeps into the same directory
    record = None
    if out is not None:
        from gearctl import __version__

        spec = {"axes": [_axis_json(a) for a in parsed], "samples": samples, "seed": seed,
                "points": len(points), "gearctl_version": __version__,
                "base_config": config_to_dict(base)}
        record = _sweep_record(out, fn_name, json.loads(json.dumps(to_jsonable(spec))))
        failed = set()
        for row in _previous_rows(out):
            h = row["point_hash"]
            if h not in current:
                others.append(row)
                continue
            done.setdefault(h, []).append(row)
            if row.get("status") != "ok":
                failed.add(h)
        if not resume:
            done.clear()
        elif retry_failed:
            for h in failed:
                done.pop(h, None)
    result = SweepResult(axes=axis_keys)
    finished: dict[int, list[dict[str, Any]]] = {}
    todo = []
    for i, (key, (overrides, cfg)) in enumerate(zip(keys, points)):
        if key in done:
            finished[i] = [{**r, "point": i} for r in done[key]]
            result.skipped += 1
        else:
            todo.append((i, key, overrides, cfg))
    if out is not None:
        if not out.is_dir():
            out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(out / "sweep.json", record)

    def flush() -> None:
        result.rows = [r for i in sorted(finished) for r in finished[i]]
        if out is not None:
            result.path = _write_table(out, others + result.rows, axis_keys)
            # a Ctrl-C during the write may have landed in a destructor (pyarrow's
            # ParquetWriter.__del__) and been dropped: stop here (gearctl._interrupt)
            raise_if_pending()

    def record_point(task: tuple, outcome: dict[str, Any]) -> None:
        i, key, overrides, cfg = task
        finished[i] = _rows_of(i, key, overrides, cfg, outcome)
        result.computed += 1
        flush()

    flush()
    ex = executor or SerialExecutor()
    try:
        if isinstance(ex, Batched):
            for task, outcome in progress(_batched_outcomes(todo, metric, ex), total=len(todo),
                                          desc=f"sweep ({fn_name}, batched)"):
                record_point(task, outcome)
        elif isinstance(ex, LocalProcesses):
            from gearctl._pool import run_tasks

            stream = run_tasks(_evaluate_task, [(t[3], metric) for t in todo], ex.workers)
            for j, ok, value in progress(stream, total=len(todo), desc=f"sweep ({fn_name})"):
                if not ok:  # the worker died (or the point could not be sent to it)
                    value = {"status": "error", "error": f"{type(value).__name__}: {value}",
                             "rows": [], "wall_time_s": math.nan}
                record_point(todo[j], value)
        else:
            for fut, task in progress(_completions(ex, todo, metric, worker_timeout), total=len(todo),
                                      desc=f"sweep ({fn_name})"):
                try:
                    outcome = fut.result()
                except Exception as exc:  # the worker itself died (lost Dask worker)
                    outcome = {"status": "error", "error": f"{type(exc).__name__}: {exc}",
                               "rows": [], "wall_time_s": math.nan}
                record_point(task, outcome)
    except BaseException:
        flush()
        raise
    return result


def _evaluate_task(task: tuple[RunConfig, str]) -> dict[str, Any]:
    """:func:`evaluate_point` on a ``(config, metric)`` pair (top level for worker processes)."""
    return evaluate_point(*task)


def _n_workers(executor: Any) -> int | None:
    """Workers connected to a Dask executor's scheduler (None if not a Dask executor / unknown)."""
    client = getattr(executor, "_client", None)
    if client is None:
        return None
    try:
        return len(client.scheduler_info().get("workers", {}))
    except Exception:
        return None


def _completions(ex: cf.Executor, todo: list[tuple], metric: str, worker_timeout: float):
    """Yield ``(future, task)`` as points finish on a concurrent.futures executor."""
    from gearctl._progress import say

    pending: dict[cf.Future, tuple] = {}
    window = _window(ex)
    queue = iter(todo)

    def top_up() -> None:
        while len(pending) < window:
            task = next(queue, None)
            if task is None:
                return
            pending[ex.submit(evaluate_point, task[3], metric)] = task

    try:
        top_up()
        idle_since: float | None = None
        while pending:
            done_now, _ = cf.wait(list(pending), timeout=1.0, return_when=cf.FIRST_COMPLETED)
            if not done_now:
                n = _n_workers(ex)
                if n == 0:
                    now = time.monotonic()
                    if idle_since is None:
                        idle_since = now
                        say(f"sweep: waiting for workers (the Dask scheduler has none; giving up "
                            f"after {worker_timeout:g} s)")
                    elif now - idle_since > worker_timeout:
                        from gearctl.errors import SolverError

                        raise SolverError(f"the Dask scheduler has had no worker for "
                                          f"{worker_timeout:g} s (--worker-timeout); finished points "
                                          "are kept, rerun to resume")
                elif n:
                    idle_since = None
                continue
            for fut in done_now:
                yield fut, pending.pop(fut)
            top_up()
    finally:
        for fut in pending:
            fut.cancel()


def _window(executor: cf.Executor) -> int:
    """How many points to keep in flight: enough to feed every worker, few enough to lose little."""
    if isinstance(executor, SerialExecutor):
        return 1
    workers = getattr(executor, "_max_workers", None)
    if isinstance(workers, int) and workers > 0:
        return 2 * workers
    return 256


def _axis_json(a: Axis | RandomAxis) -> dict[str, Any]:
    if isinstance(a, Axis):
        return {"key": a.key, "values": list(a.values)}
    return {"key": a.key, "distribution": a.distribution, "a": a.a, "b": a.b, "unit": a.unit}


def results_json(result: SweepResult) -> str:
    """The table as JSON text (for ``gearctl sweep --json``)."""
    return json.dumps(result.summary(), indent=2)
