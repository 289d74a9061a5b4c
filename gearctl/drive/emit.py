"""Drive-ready C of the digital controller: ``init`` and ``step``, no allocation, prefixed names.

``emit_controller_c(loop, options, directory, prefix="gear_")`` writes

``<prefix>controller.h``
    the API and the documentation of every array (order, units) and of the parameters;
``<prefix>controller.c``
    ``<prefix>init(state)`` and ``<prefix>step(state, meas, ref, out)``: one sample of the
    controller of :func:`gearctl.drive.sampled.controller_step_function` -- the *same* CasADi
    Function the sampled-data simulation runs -- with its work arrays on the stack;
``<prefix>law.c``
    that Function as C by ``casadi.CodeGenerator`` (``casadi_real`` = double or float, internal
    symbols prefixed), post-processed only to mark unused parameters ``(void)`` so that it
    compiles with ``gcc -Wall -Wextra -Werror -std=c99``.

Every external symbol starts with ``prefix``; there are no global variables.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from gearctl.errors import InputError

__all__ = ["emit_controller_c"]

_FUNC = re.compile(r"^((?:static )?[A-Za-z_][\w \*]*?\b(\w+)\(([^;{}()]*)\)) \{$")


def _void_unused(source: str) -> str:
    """Insert ``(void)name;`` for every parameter of every function definition."""
    out = []
    for line in source.splitlines():
        out.append(line)
        m = _FUNC.match(line)
        if m and m.group(3).strip() not in ("", "void"):
            names = [p.strip().split()[-1].lstrip("*") for p in m.group(3).split(",")]
            out.append("  " + " ".join(f"(void){n};" for n in names if n.isidentifier()))
    return "\n".join(out) + "\n"


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.12g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _doc_arrays(sl: Any, n_meas: int, r: int) -> str:
    from gearctl.drive.sampled import DISCRETE_STATES

    o = sl.options
    units = {"u_pending": "N*m, command computed at the previous sample (delay 1)",
             "u_last": "N*m, command held over the previous sample",
             "theta1_read_prev": "rad, previous pinion reading",
             "theta2_read_prev": "rad, previous gear reading",
             "omega1_filtered": "rad/s, filtered pinion speed (encoder differences)",
             "omega2_filtered": "rad/s, filtered gear speed (encoder differences)"}
    lines = [" * state[] (read and written by step):"]
    lines += [f" *   [{i}] {name} [{units[name]}]" for i, name in enumerate(DISCRETE_STATES)]
    n = len(DISCRETE_STATES)
    for i in range(sl.n_z):
        lines.append(f" *   [{n + i}] z{i}, the law's own state (integral of its tracking error) "
                     "[rad*s]")
    n += sl.n_z
    if sl.n_obs:
        nx = sl.n_x_obs
        lines += [f" *   [{n}..{n + nx - 1}] observer estimate theta1, theta2 [rad], omega1, omega2 [rad/s]"
                  + (", load torque T2 [N*m]" if nx == 5 else ""),
                  f" *   [{n + nx}..{n + nx + nx * nx - 1}] its covariance P ({nx}x{nx}, column-major) [SI]"]
    if o.encoder_counts is None:
        meas = " *   [0] theta1 [rad], [1] theta2 [rad], [2] omega1 [rad/s], [3] omega2 [rad/s] (exact)"
    elif n_meas == 1:
        meas = " *   [0] pinion encoder reading theta1 [rad] (count-interval centre)"
    else:
        meas = " *   [0] pinion reading theta1 [rad], [1] gear reading theta2 [rad]"
    out = "gear" if sl.loop.controller.output == "gear" else "pinion"
    lines += [" * meas[]:", meas, " * ref[]:"]
    lines += [f" *   [{k}] d^{k}/dt^{k} of the {out} reference angle [rad/s^{k}]" for k in range(r + 1)]
    lines += [f" *   [{r + 1}] T2_hat, the load torque the law assumes [N*m]",
              " * out[]:", " *   [0] torque command to apply now and hold until the next step [N*m]",
              " *   [1] the law's requested torque before delay and limits [N*m]"]
    return "\n".join(lines)


def emit_controller_c(loop: Any, options: Any, directory: str | os.PathLike, prefix: str = "gear_",
                      float32: bool = False, parameters: dict[str, Any] | None = None) -> list[Path]:
    """Write the discrete controller of ``loop`` under ``options`` as C (module docstring).

    Parameters
    ----------
    loop : ClosedLoop
        From :func:`gearctl.sim.cases.build_loop` (its law, model and gains are exported).
    options : DriveOptions
        Sample time, delay, limits, sensors, observer (the current loop is hardware: ignored).
    directory : path
        Output directory (created).
    prefix : str
        Prefix of every external symbol and of the file names (a C identifier start).
    float32 : bool
        ``float`` instead of ``double``.
    parameters : dict, optional
        Extra name -> value lines for the header's parameter list.

    Returns
    -------
    list of Path
        The header and the two C files.
    """
    import casadi as ca

    from gearctl.drive.sampled import build_sampled_loop, controller_step_function

    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", prefix or ""):
        raise InputError(f"'prefix' must be a C identifier such as 'gear_' (got {prefix!r})")
    sl = build_sampled_loop(loop, options, options.sample_time)
    f = controller_step_function(sl)
    r = int(loop.controller.relative_degree)
    n_state, n_meas, n_ref = f.size1_in(0), f.size1_in(1), f.size1_in(2)
    impl = f"{prefix}law_step"
    args = f.sx_in()
    g = ca.Function(impl, args, f.call(args), f.name_in(), f.name_out())
    real = "float" if float32 else "double"
    up = prefix.upper()
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".emit-") as tmp:
        gen = ca.CodeGenerator(f"{prefix}law.c", {"with_header": False, "casadi_real": real,
                                                  "prefix": prefix, "with_export": False})
        gen.add(g)
        gen.generate(str(Path(tmp)) + os.sep)
        law_c = _void_unused((Path(tmp) / f"{prefix}law.c").read_text())
    # the initial state: at rest, the command balancing the nominal load
    pair = loop.plant.pair
    u0 = float(loop.load.nominal) * pair.pinion.base_radius / pair.gear.base_radius
    init = np.zeros(n_state)
    init[0] = init[1] = u0
    if sl.n_obs:
        qe = max(options.encoder_step, 1e-9)
        P0 = np.diag([qe**2, qe**2, 1e-4, 1e-4])
        if sl.n_x_obs == 5:  # the load torque estimate starts at the nominal load
            T2_0 = float(loop.load.nominal)
            init[len(init) - 30 + 4] = T2_0
            P0 = np.diag([*np.diag(P0), max(abs(T2_0), 1.0) ** 2])
        init[len(init) - P0.size:] = P0.ravel(order="F")
    params = {"controller": loop.controller.kind, "tracked output": loop.controller.output,
              "relative degree r": r, "error-dynamics gains [K0..K_{r-1}]": list(loop.controller.gains),
              "load knowledge": loop.load_knowledge, **options.summary(), **(parameters or {})}
    param_lines = "\n".join(f" *   {k}: {_fmt(v)}" for k, v in params.items())
    header = f"""/* {prefix}controller.h -- digital {loop.controller.kind} law, generated by gearctl.
 *
 * Call {prefix}init(state) once, then {prefix}step(state, meas, ref, out) at every sample instant
 * t_k = k Ts (Ts = {options.sample_time:g} s). Arrays are {real}; SI units. No allocation,
 * no global variables; every external symbol starts with '{prefix}'.
 *
{_doc_arrays(sl, n_meas, r)}
 *
 * {prefix}init sets the controller at rest with the command T2 r1/r2 = {u0:.10g} N*m; an
 * observer starts at zero state (overwrite state[] with the measured rest state before the first
 * step). step returns 0 on success.
 *
 * Parameters this law was generated with:
{param_lines}
 */
#ifndef {up}CONTROLLER_H
#define {up}CONTROLLER_H

#define {up}N_STATE {n_state}
#define {up}N_MEAS {n_meas}
#define {up}N_REF {n_ref}
#define {up}N_OUT 2
#define {up}SAMPLE_TIME {options.sample_time:.12g}

typedef {real} {prefix}real;

void {prefix}init({prefix}real state[{up}N_STATE]);
int {prefix}step({prefix}real state[{up}N_STATE], const {prefix}real meas[{up}N_MEAS],
{" " * (len(prefix) + 9)}const {prefix}real ref[{up}N_REF], {prefix}real out[{up}N_OUT]);

#endif
"""
    init_vals = ", ".join(repr(float(v)) for v in init)
    source = f"""/* {prefix}controller.c -- see {prefix}controller.h. Generated by gearctl. */
#include "{prefix}controller.h"

#define casadi_real {prefix}real
int {impl}(const casadi_real** arg, casadi_real** res, long long int* iw, casadi_real* w, int mem);

void {prefix}init({prefix}real state[{up}N_STATE]) {{
  static const {prefix}real rest[{up}N_STATE] = {{{init_vals}}};
  int i;
  for (i = 0; i < {up}N_STATE; ++i) state[i] = rest[i];
}}

int {prefix}step({prefix}real state[{up}N_STATE], const {prefix}real meas[{up}N_MEAS],
{" " * (len(prefix) + 9)}const {prefix}real ref[{up}N_REF], {prefix}real out[{up}N_OUT]) {{
  {prefix}real next[{up}N_STATE];
  {prefix}real w[{max(1, g.sz_w())}];
  long long int iw[{max(1, g.sz_iw())}];
  const {prefix}real* arg[{max(3, g.sz_arg())}];
  {prefix}real* res[{max(2, g.sz_res())}];
  int i, status;
  arg[0] = state; arg[1] = meas; arg[2] = ref;
  res[0] = next; res[1] = out;
  status = {impl}(arg, res, iw, w, 0);
  if (status) return status;
  for (i = 0; i < {up}N_STATE; ++i) state[i] = next[i];
  return 0;
}}
"""
    paths = {f"{prefix}controller.h": header, f"{prefix}controller.c": source, f"{prefix}law.c": law_c}
    from gearctl._io import atomic_write_text

    return [atomic_write_text(out_dir / name, text) for name, text in paths.items()]
