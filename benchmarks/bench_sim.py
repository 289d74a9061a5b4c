"""Benchmark: the thesis' case 1 (pinion law, energy plant, 20 N*m) through ``gearctl simulate``.

Measured in one run, on the same closed loop (2-DOF plant, the potential-energy stiffness as
piecewise Chebyshev polynomials, the thesis' collocated law, default reference):

1. the **whole-process** wall and CPU time of ``gearctl simulate --integrator rk4 --dt 1e-6`` and
   of ``gearctl simulate --integrator auto`` (a fresh Python process each, median of the repeats:
   imports, model build, compile-cache look-up, integration, metrics and the JSON summary);
   with ``--baseline DIR`` the same for another source tree (e.g. an export of main), interleaved
   repeat by repeat so both see the same load: before/after side by side, with the largest
   relative difference of the headline metrics between the two;
2. a minimal hand-written C loop of the same equations (RK4 at the same step, called through
   ctypes; its integration time: the floor any tool can reach with RK4), compiled with
   ``gcc -O3`` and with the instruction-set flags gearctl uses for its own code
   (:func:`gearctl.sim.integrate.compiler_flags`);
3. the accuracy of each against a tight-tolerance reference (the event-aware DOPRI5 at rtol
   1e-9, which ends its steps on the stiffness jumps): max |TE - TE_ref| on the common 10 kHz
   grid, also as a fraction of the steady TE peak-to-peak (the trajectories are those of
   in-process runs with the same settings: the integrators are deterministic);
4. CasADi's virtual machine (what runs without a C compiler) against the compiled code, for
   RK4 and for the adaptive integrator, over the start of the run.

``--study`` instead compares RK4 at 1 us with ``auto`` at its default rtol over cases 1-3 x the
three laws x the plant models against DOPRI5 at rtol 1e-10 (the table of docs/simulation.md).

Timings depend on the machine's load: they are printed, never asserted. Usage:
``python benchmarks/bench_sim.py [--quick] [--repeat N] [--baseline DIR] [--study]`` (quick: 2 s
horizon, one repeat).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

C_SOURCE = r"""
#include <math.h>
typedef struct { int n_pieces; const double *lo, *hi; const double *coef; int n_coef;
                 double period, b0; int n_knots; const double *knots, *jumps, *dslope;
                 double r1, r2, J1, J2, c, T2, K0, K1; } model_t;

static double stiff(const model_t *m, double th) {
    double t = th - m->b0;
    t = t - m->period * floor(t / m->period) + m->b0;
    int j = m->n_pieces - 1;
    for (int i = 0; i < m->n_pieces - 1; ++i) if (t < m->hi[i]) { j = i; break; }
    const double *c = m->coef + j * m->n_coef;
    double x = (2.0 * t - (m->lo[j] + m->hi[j])) / (m->hi[j] - m->lo[j]);
    double b1 = 0.0, b2 = 0.0;
    for (int k = m->n_coef - 1; k >= 1; --k) { double b0 = 2.0 * x * b1 - b2 + c[k]; b2 = b1; b1 = b0; }
    return x * b1 - b2 + c[0];
}

static void ref(const model_t *m, double t, double *y) {
    y[0] = y[1] = y[2] = 0.0;
    for (int i = 0; i < m->n_knots; ++i) {
        double tau = t - m->knots[i];
        if (tau < 0.0) continue;
        y[0] += m->jumps[i] * tau * tau / 2.0 + m->dslope[i] * tau * tau * tau / 6.0;
        y[1] += m->jumps[i] * tau + m->dslope[i] * tau * tau / 2.0;
        y[2] += m->jumps[i] + m->dslope[i] * tau;
    }
}

static void rhs(const model_t *m, double t, const double *x, double *f) {
    double k = stiff(m, x[0]);
    double F = k * (m->r1 * x[0] - m->r2 * x[1]) + m->c * (m->r1 * x[2] - m->r2 * x[3]);
    double y[3];
    ref(m, t, y);
    double u = m->J1 * (y[2] + m->K1 * (y[1] - x[2]) + m->K0 * (y[0] - x[0])) + m->r1 * F;
    f[0] = x[2]; f[1] = x[3];
    f[2] = (u - m->r1 * F) / m->J1;
    f[3] = (m->r2 * F - m->T2) / m->J2;
}

/* n_out samples of n_sub RK4 steps each; out: 4 states per sample; ext: min/max TE per sample */
void run(const model_t *m, double *x, double t0, double dt, long n_sub, long n_out,
         double *out, double *ext) {
    double k1[4], k2[4], k3[4], k4[4], xt[4];
    double t = t0;
    for (long s = 0; s < n_out; ++s) {
        double lo = INFINITY, hi = -INFINITY;
        for (long i = 0; i < n_sub; ++i) {
            double te = x[1] - x[0] * m->r1 / m->r2;
            lo = te < lo ? te : lo; hi = te > hi ? te : hi;
            rhs(m, t, x, k1);
            for (int j = 0; j < 4; ++j) xt[j] = x[j] + 0.5 * dt * k1[j];
            rhs(m, t + 0.5 * dt, xt, k2);
            for (int j = 0; j < 4; ++j) xt[j] = x[j] + 0.5 * dt * k2[j];
            rhs(m, t + 0.5 * dt, xt, k3);
            for (int j = 0; j < 4; ++j) xt[j] = x[j] + dt * k3[j];
            rhs(m, t + dt, xt, k4);
            for (int j = 0; j < 4; ++j) x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            t = t0 + (s * n_sub + i + 1) * dt;
        }
        for (int j = 0; j < 4; ++j) out[4 * s + j] = x[j];
        ext[2 * s] = lo; ext[2 * s + 1] = hi;
    }
}
"""


#: Headline metrics compared between the trees with --baseline (relative difference).
HEADLINE = ("te_steady_p2p_rad", "te_steady_rms_rad", "gear_speed_ripple_p2p_rad_per_s",
            "gear_speed_ripple_rms_rad_per_s", "rms_input_torque_steady_N_m", "max_mesh_force_steady_N")


class Model(ctypes.Structure):
    _fields_ = [("n_pieces", ctypes.c_int), ("lo", ctypes.POINTER(ctypes.c_double)),
                ("hi", ctypes.POINTER(ctypes.c_double)), ("coef", ctypes.POINTER(ctypes.c_double)),
                ("n_coef", ctypes.c_int), ("period", ctypes.c_double), ("b0", ctypes.c_double),
                ("n_knots", ctypes.c_int), ("knots", ctypes.POINTER(ctypes.c_double)),
                ("jumps", ctypes.POINTER(ctypes.c_double)), ("dslope", ctypes.POINTER(ctypes.c_double)),
                ("r1", ctypes.c_double), ("r2", ctypes.c_double), ("J1", ctypes.c_double),
                ("J2", ctypes.c_double), ("c", ctypes.c_double), ("T2", ctypes.c_double),
                ("K0", ctypes.c_double), ("K1", ctypes.c_double)]


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def hand_written_loop(cfg, loop, t_end: float, dt: float, n_sub: int, flags: tuple[str, ...] = ("-O3",)):
    """Compile the C loop with ``flags``, run it, return (final state, TE samples, wall time, CPU
    time of the loop)."""
    from gearctl.sim.cases import _stiffness
    from gearctl.sim.controllers import PiecewiseStiffness

    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        return None
    tmp = Path(tempfile.mkdtemp(prefix="gearctl-bench-"))
    (tmp / "loop.c").write_text(C_SOURCE)
    subprocess.run([cc, *flags, "-shared", "-fPIC", str(tmp / "loop.c"), "-o", str(tmp / "loop.so"), "-lm"],
                   check=True)
    lib = ctypes.CDLL(str(tmp / "loop.so"))
    lib.run.argtypes = [ctypes.POINTER(Model), ctypes.POINTER(ctypes.c_double), ctypes.c_double,
                        ctypes.c_double, ctypes.c_long, ctypes.c_long, ctypes.POINTER(ctypes.c_double),
                        ctypes.POINTER(ctypes.c_double)]
    pw = PiecewiseStiffness(_stiffness(cfg.pair, cfg.plant_model))
    lo = np.array([p[0] for p in pw.pieces])
    hi = np.array([p[1] for p in pw.pieces])
    coef = np.ascontiguousarray(np.vstack([p[2] for p in pw.pieces]).ravel())
    knots, jumps, dslope = (np.ascontiguousarray(a, dtype=float) for a in cfg.profile._knots)
    from gearctl.models import pair2dof

    c_m = pair2dof(cfg.pair, pw, damping_ratio=cfg.damping_ratio).metadata["c_m"]
    pair = cfg.pair
    gains = cfg._gains()
    m = Model(len(pw.pieces), _ptr(lo), _ptr(hi), _ptr(coef), pw.pieces[0][2].size, pw.period,
              pw.breaks[0], knots.size, _ptr(knots), _ptr(jumps), _ptr(dslope),
              pair.pinion.base_radius, pair.gear.base_radius, pair.pinion.polar_moment_of_inertia,
              pair.gear.polar_moment_of_inertia, c_m, float(cfg.load.nominal), gains[0], gains[1])
    n_out = round(t_end / (n_sub * dt))
    x = np.ascontiguousarray(loop.x0[:4].copy())
    out = np.zeros(4 * n_out)
    ext = np.zeros(2 * n_out)
    t0, c0 = time.perf_counter(), time.process_time()
    lib.run(ctypes.byref(m), _ptr(x), 0.0, dt, n_sub, n_out, _ptr(out), _ptr(ext))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    xs = out.reshape(n_out, 4).T
    return x, xs[1] - xs[0] / pair.gear_ratio, wall, cpu


def whole_process(args: list[str], repeat: int, root: Path | None = None) -> tuple[float, float, dict]:
    """Median wall and CPU (user + system, compiler children included) time of
    ``python -m gearctl simulate ARGS`` over ``repeat`` fresh processes of the source tree
    ``root`` (default: this one), and the last summary."""
    import resource

    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    walls, cpus, summary = [], [], {}
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "gearctl", "simulate", "-q", *args, "--json"],
                              capture_output=True, text=True, env=env, check=False, cwd=root)
        walls.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        if proc.returncode != 0:
            raise RuntimeError(f"gearctl simulate {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
        summary = json.loads(proc.stdout)
    return statistics.median(walls), statistics.median(cpus), summary


#: Headline metrics of the integrator study: key -> (label, relative?) (absolute for near-zero means).
STUDY_METRICS = {
    "gear_speed_ripple_p2p_rad_per_s": ("ripple p2p", True),
    "gear_speed_ripple_rms_rad_per_s": ("ripple RMS", True),
    "te_steady_p2p_rad": ("TE p2p", True),
    "gear_speed_error_steady_mean_rad_per_s": ("speed error mean", False),
}


def _support_pair():
    """The default pair with both gears held at h_f = r_f / r_int = 3 (inside Sainsot's fit), so
    that the energy-foundation model applies."""
    from gearctl.catalog import default_pair

    p = default_pair()
    return type(p)(p.pinion.evolve(support_diameter=2 * p.pinion.root_radius / 3),
                   p.gear.evolve(support_diameter=2 * p.gear.root_radius / 3))


def study(t_end: float, plants: list[str], cases: list[int], laws: list[str], ref_rtol: float) -> list[dict]:
    """RK4 at 1 us against ``auto`` at its default rtol over cases x laws x plant models.

    Per scenario: CPU time of ``simulate`` (compile cached by a short warm-up run; the closed
    loop's build and the metrics included, the same for both), and the error of each against
    the event-aware DOPRI5 at ``ref_rtol``: max |TE - TE_ref| on the common 10 kHz grid and the
    error of each headline metric (:data:`STUDY_METRICS`). Prints one markdown row per scenario.
    """
    from gearctl import defaults
    from gearctl.sim.cases import scenario, simulate

    rate = 1e4
    rows = []
    print("| plant | case | law | rk4 CPU [s] | auto CPU [s] | auto steps (rejected) | "
          "max TE error rk4 / auto [rad] | "
          + " | ".join(f"{lab} error rk4 / auto" for lab, _ in STUDY_METRICS.values())
          + " | auto vs rk4, worst headline |")
    print("|" + "---|" * (8 + len(STUDY_METRICS)))
    for plant in plants:
        extra = {"pair": _support_pair()} if plant == "energy-foundation" else {}
        for case in cases:
            for law in laws:
                base = {"case": case, "controller": law, "plant_model": plant, "output_rate": rate,
                        "load_knowledge": "nominal", **extra}
                res, cpu = {}, {}
                for name, kw in (("rk4", {"method": "rk4", "dt": defaults.DT}), ("auto", {"method": "auto"}),
                                 ("ref", {"method": "auto", "rtol": ref_rtol})):
                    simulate(scenario(**base, t_end=0.01, **kw))  # compile (cached)
                    c0 = time.process_time()
                    res[name] = simulate(scenario(**base, t_end=t_end, **kw))
                    cpu[name] = time.process_time() - c0
                ref = res["ref"]
                row = {"plant": plant, "case": case, "law": law, "cpu_rk4": cpu["rk4"],
                       "cpu_auto": cpu["auto"], "auto_steps": res["auto"].info["steps"],
                       "auto_rejected": res["auto"].info["rejected_steps"]}
                m_ref = ref.metrics()
                cells = []
                for name in ("rk4", "auto"):
                    r = res[name]
                    if r.t.shape != ref.t.shape or np.max(np.abs(r.t - ref.t)) > 1e-9:
                        raise RuntimeError("storage grids differ")
                    row[f"te_err_{name}"] = float(np.max(np.abs(r.te - ref.te)))
                    m = r.metrics()
                    for key, (_, rel) in STUDY_METRICS.items():
                        err = abs(m[key] - m_ref[key])
                        row[f"{key}_{name}"] = err / abs(m_ref[key]) if rel else err
                    row[f"metrics_{name}"] = m
                agree = 0.0
                for key, (_, rel) in STUDY_METRICS.items():
                    if rel:
                        a, b = row["metrics_auto"][key], row["metrics_rk4"][key]
                        agree = max(agree, abs(a - b) / abs(b))
                row["agree"] = agree
                for key, (_, rel) in STUDY_METRICS.items():
                    fmt = (lambda v: f"{v:.1e}") if rel else (lambda v: f"{v:.1e} rad/s")
                    cells.append(f"{fmt(row[key + '_rk4'])} / {fmt(row[key + '_auto'])}")
                print(f"| {plant} | {case} | {law} | {cpu['rk4']:.2f} | {cpu['auto']:.2f} | "
                      f"{row['auto_steps']:,} ({row['auto_rejected']:,}) | {row['te_err_rk4']:.1e} / "
                      f"{row['te_err_auto']:.1e} | " + " | ".join(cells) + f" | {agree:.1e} |", flush=True)
                rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    warnings.simplefilter("ignore")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s horizon, one repeat")
    ap.add_argument("--repeat", type=int, default=None, help="processes per command (default 3, quick 1)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="source tree of another gearctl version (e.g. an export of main) whose "
                         "whole-process times are measured in the same run, interleaved (before/after)")
    ap.add_argument("--study", action="store_true",
                    help="instead: RK4 at 1 us vs auto over cases 1-3 x laws x plant models against a "
                         "DOPRI5 reference (markdown table; minutes)")
    ap.add_argument("--study-t-end", type=float, default=5.0, help="horizon of the study [s] (default 5)")
    ap.add_argument("--study-plants", default="energy,iso6336,fe,energy-foundation")
    ap.add_argument("--study-cases", default="1,2,3")
    ap.add_argument("--study-laws", default="baseline,pinion,gear")
    ap.add_argument("--study-ref-rtol", type=float, default=1e-10)
    args = ap.parse_args(argv)
    os.environ.setdefault("GEARCTL_QUIET", "1")
    if args.study:
        rows = study(args.study_t_end, args.study_plants.split(","),
                     [int(c) for c in args.study_cases.split(",")], args.study_laws.split(","),
                     args.study_ref_rtol)
        faster = sum(r["cpu_auto"] < r["cpu_rk4"] for r in rows)
        better = sum(r["te_err_auto"] <= r["te_err_rk4"] for r in rows)
        print(f"auto faster in {faster}/{len(rows)}, TE at least as accurate in {better}/{len(rows)}; "
              f"CPU rk4 / auto {sum(r['cpu_rk4'] for r in rows) / sum(r['cpu_auto'] for r in rows):.2f}x "
              "overall")
        return 0

    import gearctl.sim.integrate as integ
    from gearctl.sim.cases import build_loop, scenario, simulate

    t_end = 2.0 if args.quick else 20.0
    repeat = args.repeat or (1 if args.quick else 3)
    dt, rate = 1e-6, 1e4
    common = {"case": 1, "controller": "pinion", "plant_model": "energy", "t_end": t_end,
              "output_rate": rate, "load_knowledge": "nominal"}
    cli = ["--case", "1", "--controller", "pinion", "--plant-model", "energy",
           "--output-rate", f"{rate}Hz", "--load-knowledge", "nominal"]
    rk4_args = ["--integrator", "rk4", "--dt", f"{dt}s"]
    auto_args = ["--integrator", "auto"]
    print(f"case 1, pinion law, energy plant, {t_end:g} s; RK4 at dt = {dt:g} s = {round(t_end / dt):,} "
          f"steps; storage {rate:g} Hz; {repeat} process(es) per command; machine load "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; compiler flags "
          f"{' '.join(integ.compiler_flags())}")

    trees: dict[str, Path | None] = {"this tree": None}
    if args.baseline is not None:
        trees = {"baseline": args.baseline.resolve(), **trees}
    # warm the compile caches so that the whole-process times measure a user's second run
    for root in trees.values():
        for extra in (rk4_args, auto_args):
            whole_process([*cli, "--t-end", "0.5s", *extra], 1, root)  # >= 4096 samples: the map too

    # 1. whole-process times, the trees interleaved repeat by repeat (same load for both)
    runs: dict[tuple[str, str], list[tuple[float, float, dict]]] = {}
    for _ in range(repeat):
        for label, root in trees.items():
            for method, extra in (("rk4", rk4_args), ("auto", auto_args)):
                runs.setdefault((label, method), []).append(
                    whole_process([*cli, "--t-end", f"{t_end}s", *extra], 1, root))
    whole = {k: (statistics.median(r[0] for r in v), statistics.median(r[1] for r in v), v[-1][2])
             for k, v in runs.items()}
    for (label, method), (w, c, s) in whole.items():
        rej = f", {s['rejected_steps']:,} rejected" if method == "auto" else ""
        print(f"  gearctl simulate {method:4s} ({label:9s}) {w:7.2f} s wall, {c:6.2f} s CPU, whole process "
              f"(integration {s['wall_time_s']:.2f} s wall, {s['steps']:,} steps{rej})")
    w_rk4, c_rk4, _ = whole[("this tree", "rk4")]
    w_auto, c_auto, _ = whole[("this tree", "auto")]

    # 2. the hand-written C loop: gcc -O3 (the issue's reference) and with the vector/FMA flags
    # gearctl compiles its own code with (-std=gnu89 dropped: the loop is C99 and calls no fmin)
    cfg = scenario(**common, dt=dt)
    loop = build_loop(cfg)
    c_flags = {"-O3": ("-O3",)}
    extra = tuple(f for f in integ.compiler_flags() if f != "-std=gnu89")
    if extra != ("-O3",):
        c_flags[" ".join(extra)] = extra
    hand_runs: dict[str, list] = {k: [] for k in c_flags}
    hand = None
    for _ in range(repeat):
        for label, flags in c_flags.items():
            hand = hand_written_loop(cfg, loop, t_end, dt, round(1 / (rate * dt)), flags)
            if hand is None:
                break
            hand_runs[label].append(hand)
    c_loop: dict[str, tuple[float, float]] = {}
    if hand is not None:
        te_hand = hand[1]
        for label, rs in hand_runs.items():
            c_loop[label] = (statistics.median(r[2] for r in rs), statistics.median(r[3] for r in rs))
            print(f"  hand-written C loop, gcc {label:22s} {c_loop[label][0]:7.2f} s wall, "
                  f"{c_loop[label][1]:6.2f} s CPU, integration only "
                  f"({round(t_end / dt) / c_loop[label][1] / 1e6:.2f} M steps per CPU second)")

    # 3. accuracy against the tight-tolerance reference (same settings, in-process)
    ref = simulate(scenario(**common, method="auto", rtol=1e-9))
    te_ref = ref.te
    steady = ref.t >= ref.steady_start
    p2p = float(np.ptp(te_ref[steady]))
    errs = {}
    for name, kw in (("rk4", {"method": "rk4", "dt": dt}), ("auto", {"method": "auto"})):
        r = simulate(scenario(**common, **kw))
        errs[name] = float(np.max(np.abs(r.te - te_ref)))
    if hand is not None:
        errs["C loop"] = float(np.max(np.abs(te_hand - te_ref[1:te_hand.size + 1])))
    print(f"  accuracy vs auto at rtol 1e-9 ({ref.info['steps']:,} steps): max |TE - TE_ref| "
          + ", ".join(f"{k} {v:.2e} rad ({v / p2p:.2%} of the steady TE p2p)" for k, v in errs.items()))

    # 4. CasADi's virtual machine (no C compiler) against the compiled code, per integrator: CPU
    # time over the first `t_vm` seconds (after a warm-up), and the same stretch compiled
    t_vm = 0.02 if args.quick else 1.0
    vm_cost: dict[tuple[str, str], float] = {}
    for method in ("rk4", "auto"):
        for mode in ("compiled", "vm"):
            lp = build_loop(cfg)
            saved = integ.compile_casadi
            if mode == "vm":
                integ.compile_casadi = lambda f: f
            try:
                integ.integrate(lp, t_end=0.001, method=method, dt=dt, output_rate=rate)
                c0 = time.process_time()
                integ.integrate(lp, t_end=t_vm, method=method, dt=dt, output_rate=rate)
                vm_cost[(method, mode)] = time.process_time() - c0
            finally:
                integ.compile_casadi = saved
    vm_factor = vm_cost[("rk4", "vm")] / vm_cost[("rk4", "compiled")]
    for method in ("rk4", "auto"):
        print(f"  CasADi VM (no C compiler), {method:4s}: {vm_cost[(method, 'vm')]:.2f} s CPU vs compiled "
              f"{vm_cost[(method, 'compiled')]:.2f} s for the first {t_vm:g} s "
              f"({vm_cost[(method, 'vm')] / vm_cost[(method, 'compiled')]:.1f}x)")
    vm_ratio = vm_cost[("auto", "vm")] / vm_cost[("rk4", "vm")]
    print(f"  without a compiler, auto / rk4 in the VM: {vm_ratio:.2f}x "
          f"the CPU time over the first {t_vm:g} s (the run-up from rest, where auto's steps are longest)")

    print("ratios (from this run; the machine's load makes wall times noisy, CPU times less so):")
    for label, (wc, cc) in c_loop.items():
        print(f"  gearctl simulate rk4  / C loop (gcc {label}): {w_rk4 / wc:6.2f}x the wall time, "
              f"{c_rk4 / cc:6.2f}x the CPU time")
        print(f"  gearctl simulate auto / C loop (gcc {label}): {w_auto / wc:6.2f}x the wall time, "
              f"{c_auto / cc:6.2f}x the CPU time, {errs['C loop'] / errs['auto']:.1f}x more accurate")
    if "baseline" in trees:
        for method in ("rk4", "auto"):
            wb, cb, sb = whole[("baseline", method)]
            wn, cn, sn = whole[("this tree", method)]
            diffs = [abs(sn[k] - sb[k]) / abs(sb[k]) for k in HEADLINE if sb.get(k) and sn.get(k) is not None]
            print(f"  {method:4s} this tree / baseline: {wn / wb:6.2f}x the wall time, {cn / cb:6.2f}x the "
                  f"CPU time; headline metrics differ by <= {max(diffs, default=0.0):.1e} (relative)")
    print(f"  gearctl simulate rk4 / auto    : {c_rk4 / c_auto:6.2f}x the CPU time (auto faster when > 1)")
    print(f"  RK4 error / auto error         : {errs['rk4'] / errs['auto']:6.2f}x")
    print(f"  VM / compiled (rk4)            : {vm_factor:6.1f}x slower per step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
