"""A torsional drivetrain described as data: bodies, shafts, meshes, a motor and a load.

A :class:`Drivetrain` is a set of rigid :class:`Body` objects (rotors, gears, hubs) joined by
torsional :class:`Shaft` springs (bodies on one shaft) and by gear :class:`Mesh` contacts (each
with its own mesh stiffness, damping and phase). :meth:`Drivetrain.system` generates the
:class:`~gearctl.symbolic.UnderactuatedSystem` with named states, input and output.

Equations (SI). Every body's angle is measured positive in its own sense of drive rotation
(external gears turn opposite ways; this keeps every ratio positive). For mesh j from the
driving body a (base radius r_a of its gear) to the driven body b (base radius r_b):

    delta_j = r_a theta_a - r_b theta_b                               [m]
    F_j     = s_j k_j(theta_a + phi_j) delta_j + c_j delta_j'          [N]

which adds +r_a F_j to the left-hand-side force k of body a (``M q'' + k = g + B u``: the mesh
brakes the driver) and -r_b F_j to body b (it drives the driven body), exactly the
2-DOF pair of :mod:`gearctl.models.pair2dof` (thesis Eqs. 5.60-5.62) for one mesh. A shaft
spring between bodies c, d adds k_t (theta_c - theta_d) + c_t (theta_c' - theta_d') to c and
its negative to d. The motor torque u = T_m drives the motor body; the load torque T_L > 0
resists on the load body (g = -T_L there). Each mesh's stiffness is a function of its own
driving body's angle with period 2 pi / z_driver, so the mesh frequencies of a train are in
general incommensurate.

Parameters p (``system.param_names``): ``[T_L, s_<mesh>..., phi_<mesh>...]`` -- load torque
[N*m], a stiffness scale [-] and a phase [rad] per mesh, in mesh order. For one mesh this is
``[T2, s, phi1]`` of :func:`~gearctl.models.pair2dof`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from gearctl._validate import check_finite, check_positive, check_range
from gearctl.errors import InputError
from gearctl.models._common import PairConstants, mesh_damping, spur_section, stiffness_expression
from gearctl.symbolic.underactuated import UnderactuatedSystem

__all__ = ["Body", "Drivetrain", "Mesh", "Shaft", "derive_train", "drivetrain_from_pair"]

#: Output names understood by :meth:`Drivetrain.system` besides body names and ``mesh:<name>``.
OUTPUT_ALIASES = ("output-shaft", "input-shaft")
#: Relative tolerance of a stated ratio or centre distance against the gears' own value [-].
RATIO_RTOL = 1e-3


@dataclass(frozen=True)
class Body:
    """A rigid rotating body.

    Parameters
    ----------
    name : str
        Unique name; the body's coordinate is ``theta_<name>`` (``theta<name>`` for a digit).
    inertia : float
        Polar moment of inertia about its axis [kg*m^2], > 0.
    """

    name: str
    inertia: float

    def __post_init__(self) -> None:
        _check_name("body", self.name)
        object.__setattr__(self, "inertia", check_positive(f"body {self.name!r}: inertia",
                                                           self.inertia, "kg*m^2"))

    @property
    def coordinate(self) -> str:
        return f"theta{self.name}" if self.name.isdigit() else f"theta_{self.name}"


@dataclass(frozen=True)
class Shaft:
    """A torsional shaft spring between two bodies (on one axis).

    Parameters
    ----------
    name : str
        Shaft name (used in error messages).
    bodies : (str, str)
        The two bodies it joins.
    stiffness : float
        Torsional stiffness k_t [N*m/rad], > 0.
    damping : float
        Torsional damping c_t [N*m*s/rad], >= 0 (default 0).
    """

    name: str
    bodies: tuple[str, str]
    stiffness: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        _check_name("shaft", self.name)
        b = tuple(self.bodies)
        if len(b) != 2 or b[0] == b[1]:
            raise InputError(f"shaft {self.name!r}: 'bodies' must name two different bodies "
                             f"(got {list(b)})")
        object.__setattr__(self, "bodies", (str(b[0]), str(b[1])))
        object.__setattr__(self, "stiffness", check_positive(
            f"shaft {self.name!r}: stiffness", self.stiffness, "N*m/rad"))
        object.__setattr__(self, "damping", check_positive(
            f"shaft {self.name!r}: damping", self.damping, "N*m*s/rad", allow_zero=True))


@dataclass(frozen=True)
class Mesh:
    """A gear mesh (a stage) between a driving and a driven body.

    Parameters
    ----------
    name : str
        Stage name (used in parameter names ``s_<name>``, ``phi_<name>`` and in errors).
    pair : GearPair
        Geometry: ``pair.pinion`` sits on ``driver``, ``pair.gear`` on ``driven``.
    driver, driven : str
        Body names.
    stiffness : MeshStiffness, FourierSeries, float or callable
        Mesh stiffness along the line of action [N/m] as a function of the driver's angle
        (see :func:`~gearctl.models.pair2dof`).
    damping : float, optional
        Mesh damping c [N*s/m]; default from ``damping_ratio``.
    damping_ratio : float
        zeta [-] of this mesh's mode between the two bodies, c = 2 zeta sqrt(k_mean m_e),
        m_e = J_a J_b / (J_a r_b^2 + J_b r_a^2) with the bodies' inertias (default 0.07).
    phase : float
        Default stiffness phase phi [rad] (a parameter of the system).
    n_harmonics : int
        Harmonics of the Fourier series of a MeshStiffness (default 10).
    """

    name: str
    pair: Any
    driver: str
    driven: str
    stiffness: Any
    damping: float | None = None
    damping_ratio: float = 0.07
    phase: float = 0.0
    n_harmonics: int = 10

    def __post_init__(self) -> None:
        _check_name("mesh", self.name)
        if not (hasattr(self.pair, "pinion")
                and hasattr(getattr(spur_section(self.pair), "pinion", None), "base_radius")):
            raise InputError(f"stage {self.name!r}: 'pair' must be a gearctl.geometry.GearPair "
                             f"(got {type(self.pair).__name__})")
        if self.driver == self.driven:
            raise InputError(f"stage {self.name!r}: driver and driven body are both "
                             f"{self.driver!r}")
        object.__setattr__(self, "phase", check_finite(f"stage {self.name!r}: phase",
                                                       self.phase, "rad"))

    @property
    def ratio(self) -> float:
        """Speed ratio z_driven / z_driver [-]."""
        return self.pair.gear.teeth / self.pair.pinion.teeth

    @property
    def section(self) -> Any:
        """The spur pair the torsional equations use: ``pair`` itself, or the transverse section
        of a :class:`~gearctl.geometry.HelicalPair` (transverse base radii, the gears' inertias;
        :func:`gearctl.models._common.spur_section`)."""
        return spur_section(self.pair)

    @property
    def helical(self) -> bool:
        """Whether this stage is a helical mesh."""
        return self.section is not self.pair


def _check_name(kind: str, name: Any) -> None:
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
        raise InputError(f"{kind} name must be a non-empty string of letters, digits, '_' or '-' "
                         f"(got {name!r})")


@dataclass(frozen=True)
class Drivetrain:
    """A parallel-axis drivetrain (see the module docstring for the equations).

    Parameters
    ----------
    bodies : sequence of Body
    meshes : sequence of Mesh
        The stages, in order from the motor to the load.
    motor : str
        Body driven by the motor torque u [N*m].
    load : str
        Body carrying the resisting load torque T_L [N*m] (the output shaft).
    shafts : sequence of Shaft
        Torsional springs between bodies (default none: each body is one rigid shaft).
    load_torque : float
        Default T_L [N*m] (p[0]; default 20).
    total_ratio : float, optional
        Stated overall ratio; must equal the product of the stage ratios on the path from the
        motor to the load within :data:`RATIO_RTOL`.
    name : str
    torque_limit : float, optional
        Peak torque the motor can deliver [N*m] (> 0; default None: unlimited). It does not
        change the dynamics: the train verdict (:mod:`gearctl.run.train`) flags a law whose
        requested peak |u| exceeds it and never ranks it, as the pair's ``[drive] torque_limit``.

    Raises
    ------
    InputError
        Duplicate names, a stage or shaft naming an unknown body, bodies not connected to the
        motor, a load on the motor body, or ratios that do not multiply to ``total_ratio``;
        each message names the stage or shaft.
    """

    bodies: tuple[Body, ...]
    meshes: tuple[Mesh, ...]
    motor: str
    load: str
    shafts: tuple[Shaft, ...] = field(default=())
    load_torque: float = 20.0
    total_ratio: float | None = None
    name: str = "drivetrain"
    torque_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bodies", tuple(self.bodies))
        object.__setattr__(self, "meshes", tuple(self.meshes))
        object.__setattr__(self, "shafts", tuple(self.shafts))
        where = f"train {self.name!r}"
        for kind, items, cls in (("body", self.bodies, Body), ("stage", self.meshes, Mesh),
                                 ("shaft", self.shafts, Shaft)):
            for it in items:
                if not isinstance(it, cls):
                    raise InputError(f"{where}: every {kind} must be a {cls.__name__} "
                                     f"(got {type(it).__name__})")
            names = [it.name for it in items]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise InputError(f"{where}: duplicate {kind} name(s) {dup}")
        if not self.bodies:
            raise InputError(f"{where}: needs at least one body")
        if not self.meshes:
            raise InputError(f"{where}: needs at least one stage (mesh)")
        known = {b.name for b in self.bodies}
        for m in self.meshes:
            for role in ("driver", "driven"):
                if getattr(m, role) not in known:
                    raise InputError(f"{where}, stage {m.name!r}: {role} body {getattr(m, role)!r} "
                                     f"is not one of the bodies {sorted(known)}")
        for s in self.shafts:
            for b in s.bodies:
                if b not in known:
                    raise InputError(f"{where}, shaft {s.name!r}: body {b!r} is not one of the "
                                     f"bodies {sorted(known)}")
        for role in ("motor", "load"):
            if getattr(self, role) not in known:
                raise InputError(f"{where}: {role} body {getattr(self, role)!r} is not one of the "
                                 f"bodies {sorted(known)}")
        if self.motor == self.load:
            raise InputError(f"{where}: the load must not sit on the motor body {self.motor!r}")
        object.__setattr__(self, "load_torque", check_finite(f"{where}: load_torque",
                                                             self.load_torque, "N*m"))
        if self.torque_limit is not None:
            object.__setattr__(self, "torque_limit", check_positive(
                f"{where}: torque_limit", self.torque_limit, "N*m"))
        speeds = self.speed_ratios()  # raises for bodies not connected
        if self.total_ratio is not None:
            total = check_positive(f"{where}: total_ratio", self.total_ratio)
            product = 1.0 / speeds[self.load]
            if not math.isclose(product, total, rel_tol=RATIO_RTOL):
                stages = ", ".join(f"{m.name} {m.ratio:.6g}" for m in self.meshes)
                raise InputError(f"{where}: the stage ratios ({stages}) multiply to {product:.6g} "
                                 f"from motor to load, not the stated total_ratio {total:.6g}")
            object.__setattr__(self, "total_ratio", total)

    # -- kinematics ---------------------------------------------------------------------------
    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise InputError(f"train {self.name!r}: no body {name!r} (bodies: "
                         f"{[b.name for b in self.bodies]})")

    def _links(self) -> list[tuple[str, str, float, str, str]]:
        """Every mesh and shaft both ways: (from body, to body, speed ratio, "stage" or "shaft",
        its name)."""
        links: list[tuple[str, str, float, str, str]] = []
        for m in self.meshes:
            rr = m.pair.pinion.teeth / m.pair.gear.teeth
            links += [(m.driver, m.driven, rr, "stage", m.name),
                      (m.driven, m.driver, 1.0 / rr, "stage", m.name)]
        for sh in self.shafts:
            links += [(sh.bodies[0], sh.bodies[1], 1.0, "shaft", sh.name),
                      (sh.bodies[1], sh.bodies[0], 1.0, "shaft", sh.name)]
        return links

    def power_path(self) -> tuple[str, ...]:
        """Names of the stages (and shafts) on the chain from the motor to the load body, in order
        (a depth-first search over the meshes and shafts; the trains here are chains)."""
        links = self._links()
        stack: list[tuple[str, tuple[str, ...], frozenset[str]]] = [
            (self.motor, (), frozenset({self.motor}))]
        while stack:
            body, path, seen = stack.pop()
            if body == self.load:
                return path
            for a, b, _, _, name in links:
                if a == body and b not in seen:
                    stack.append((b, (*path, name), seen | {b}))
        return ()

    def speed_ratios(self) -> dict[str, float]:
        """Kinematic speed of every body per unit motor speed [-] (rigid teeth and shafts).

        Raises InputError naming the bodies (and their stages/shafts) that no chain of shafts
        and meshes connects to the motor, or a closed loop of meshes with inconsistent ratios.
        """
        speed = {self.motor: 1.0}
        frontier = [self.motor]
        links = self._links()
        while frontier:
            a = frontier.pop()
            for src, dst, rr, kind, name in links:
                if src != a:
                    continue
                what = f"{kind} {name!r}"
                w = speed[a] * rr
                if dst in speed:
                    if not math.isclose(speed[dst], w, rel_tol=1e-9):
                        raise InputError(f"train {self.name!r}, {what}: closes a loop with "
                                         f"inconsistent ratios (body {dst!r} would turn at "
                                         f"{w:.6g} and {speed[dst]:.6g} x the motor speed)")
                    continue
                speed[dst] = w
                frontier.append(dst)
        loose = [b.name for b in self.bodies if b.name not in speed]
        if loose:
            where = []
            for m in self.meshes:
                if m.driver in loose or m.driven in loose:
                    where.append(f"stage {m.name!r}")
            for s in self.shafts:
                if set(s.bodies) & set(loose):
                    where.append(f"shaft {s.name!r}")
            at = f" ({', '.join(where)})" if where else ""
            raise InputError(f"train {self.name!r}: body/bodies {loose}{at} are not connected to "
                             f"the motor body {self.motor!r} by any shaft or mesh -- the shafts do "
                             f"not connect")
        return speed

    # -- the model ----------------------------------------------------------------------------
    def _resolve_output(self, output: str) -> tuple[str, str | None]:
        if output == "output-shaft":
            return "body", self.load
        if output == "input-shaft":
            return "body", self.motor
        if isinstance(output, str) and output.startswith("mesh:"):
            name = output[5:]
            if name not in [m.name for m in self.meshes]:
                raise InputError(f"'output' = {output!r}: no stage {name!r} (stages: "
                                 f"{[m.name for m in self.meshes]})")
            return "mesh", name
        if output in [b.name for b in self.bodies]:
            return "body", output
        raise InputError(f"'output' must be one of {list(OUTPUT_ALIASES)}, a body name "
                         f"{[b.name for b in self.bodies]} or 'mesh:<stage>' (got {output!r})")

    def param_names(self) -> list[str]:
        """``[T_L, s_<mesh>..., phi_<mesh>...]`` (``[T2, s, phi1]`` for one mesh)."""
        if len(self.meshes) == 1:
            return ["T2", "s", "phi1"]
        return (["T_L"] + [f"s_{m.name}" for m in self.meshes]
                + [f"phi_{m.name}" for m in self.meshes])

    def system(self, output: str = "output-shaft", *, reference_speed: float = 400.0
               ) -> UnderactuatedSystem:
        """Generate the :class:`~gearctl.symbolic.UnderactuatedSystem` of the train.

        Parameters
        ----------
        output : str
            ``"output-shaft"`` (the load body), ``"input-shaft"`` (the motor body), any body
            name, or ``"mesh:<stage>"`` for that stage's deflection delta [m].
        reference_speed : float
            Motor speed scale [rad/s] of the random sample states used by the numerical checks
            (default 400; every body's speed scale follows from the ratios).

        Returns
        -------
        UnderactuatedSystem
            State ``[theta_<body>..., dtheta_<body>...]`` in body order, input ``T_m`` [N*m],
            parameters :meth:`param_names`; ``metadata`` holds the train, the per-mesh
            constants (``meshes``: list of dicts with r_a, r_b, c, k_mean, period, ``force``
            Function (x, p) -> F [N]) and ``stiffness_functions``.
        """
        kind, target = self._resolve_output(output)
        w_ref = check_range("reference_speed", reference_speed, 0.0, 1e5, "rad/s",
                            low_inclusive=False)
        speeds = self.speed_ratios()
        idx = {b.name: i for i, b in enumerate(self.bodies)}
        nb = len(self.bodies)
        q = ca.vertcat(*[ca.SX.sym(b.coordinate) for b in self.bodies])
        dq = ca.vertcat(*[ca.SX.sym("d" + b.coordinate) for b in self.bodies])
        nm = len(self.meshes)
        TL = ca.SX.sym(self.param_names()[0])
        s_sym = [ca.SX.sym(n) for n in self.param_names()[1:1 + nm]]
        phi_sym = [ca.SX.sym(n) for n in self.param_names()[1 + nm:]]
        p = ca.vertcat(TL, *s_sym, *phi_sym)
        values = [self.load_torque] + [1.0] * nm + [m.phase for m in self.meshes]
        kvec = [ca.SX(0) for _ in range(nb)]
        mesh_info: list[dict[str, Any]] = []
        aliases = []
        deltas = {}
        for j, m in enumerate(self.meshes):
            a, b = idx[m.driver], idx[m.driven]
            ra, rb = float(m.section.pinion.base_radius), float(m.section.gear.base_radius)
            period = 2.0 * math.pi / m.pair.pinion.teeth
            try:
                K, k_mean, k_desc = stiffness_expression(m.stiffness, q[a], phi_sym[j],
                                                         m.n_harmonics, period)
            except InputError as exc:
                raise InputError(f"train {self.name!r}, stage {m.name!r}: {exc}") from None
            km = s_sym[j] * K
            Ja, Jb = self.bodies[a].inertia, self.bodies[b].inertia
            consts = PairConstants(ra, rb, Ja, Jb, k_mean, 0.0, period)
            try:
                c = mesh_damping(m.damping, m.damping_ratio, k_mean, consts.equivalent_mass)
            except InputError as exc:
                raise InputError(f"train {self.name!r}, stage {m.name!r}: {exc}") from None
            delta = ra * q[a] - rb * q[b]
            ddelta = ra * dq[a] - rb * dq[b]
            force = km * delta + c * ddelta
            kvec[a] = kvec[a] + ra * force
            kvec[b] = kvec[b] - rb * force
            deltas[m.name] = delta
            label = "k_m" if nm == 1 else f"k_{m.name}"
            arg = r"\theta_1 + \phi_1" if nm == 1 else rf"\theta_{{{m.driver}}} + \phi_{{{m.name}}}"
            aliases.append((km, (label, rf"{label}\left({arg}\right)")))
            th = ca.SX.sym("theta_eval")
            mesh_info.append({
                "name": m.name, "driver": m.driver, "driven": m.driven, "r_a": ra, "r_b": rb,
                "c": c, "k_mean": k_mean, "period": period, "stiffness": k_desc,
                "constants": PairConstants(ra, rb, Ja, Jb, k_mean, c, period),
                "stiffness_function": ca.Function(f"k_{m.name}", [th, p],
                                                  [ca.substitute(km, q[a], th)],
                                                  ["theta", "p"], ["k"]),
                "force": ca.Function(f"F_{m.name}", [ca.vertcat(q, dq), p], [force],
                                     ["x", "p"], ["F"]),
            })
        for s in self.shafts:
            c_, d_ = idx[s.bodies[0]], idx[s.bodies[1]]
            torque = s.stiffness * (q[c_] - q[d_]) + s.damping * (dq[c_] - dq[d_])
            kvec[c_] = kvec[c_] + torque
            kvec[d_] = kvec[d_] - torque
        M = ca.diag(ca.vertcat(*[b.inertia for b in self.bodies]))
        k = ca.vertcat(*kvec)
        g = ca.vertcat(*[(-TL if b.name == self.load else ca.SX(0)) for b in self.bodies])
        B = ca.SX.zeros(nb, 1)
        B[idx[self.motor], 0] = 1.0
        y = q[idx[target]] if kind == "body" else deltas[target]
        scale = [1.0] * nb + [w_ref * speeds[b.name] for b in self.bodies]
        return UnderactuatedSystem(
            q, dq, M, k, g, B, y, p, values,
            param_names=self.param_names(), aliases=aliases, sample_scale=scale,
            name=f"{self.name}[{output}]",
            metadata={"model": "drivetrain", "train": self, "output": output, "meshes": mesh_info,
                      "speed_ratios": speeds, "load_index": idx[self.load],
                      "motor_index": idx[self.motor]},
        )

    # -- numbers ------------------------------------------------------------------------------
    def operating_point(self, system: UnderactuatedSystem, motor_speed: float = 400.0,
                        load_torque: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Steady state at constant motor speed with the static deflections.

        The angles solve the static balance k(q) = g + B u (velocities zero), u = T_L / total
        ratio, with theta_motor = 0, by Newton iteration (the mesh stiffness is evaluated at the
        deflected angles); the speeds are the motor speed times the kinematic ratios. At a
        non-zero speed this is the rigid-kinematics state with the static deflections, not a
        periodic orbit of the time-varying stiffness.

        Returns
        -------
        x_op : ndarray (n,), u_op : ndarray (1,), p_op : ndarray (n_p,)
        """
        w = check_range("motor_speed", motor_speed, -1e5, 1e5, "rad/s")
        pv = system.param_vector()
        if load_torque is not None:
            pv[0] = check_finite("load_torque", load_torque, "N*m")
        speeds = system.metadata["speed_ratios"]
        nb = len(self.bodies)
        u = pv[0] * speeds[self.load]
        # static balance k(q) = g + B u is linear in q at frozen stiffness: solve with theta_m = 0
        qs = ca.SX.sym("qs", nb)
        xs = ca.vertcat(qs, ca.SX.zeros(nb))
        xsub = ca.substitute(system.k - system.g - system.B * u, system.x, xs)
        F = ca.Function("static", [qs, system.p], [xsub, ca.jacobian(xsub, qs)])
        q0 = np.zeros(nb)
        mi = system.metadata["motor_index"]
        keep = [i for i in range(nb) if i != mi]
        for _ in range(20):
            r, J = (np.array(v, dtype=float) for v in F(q0, pv))
            r = r.reshape(-1)
            step = np.linalg.lstsq(J[np.ix_(keep, keep)], -r[keep], rcond=None)[0]
            q0[keep] += step
            if np.max(np.abs(step)) < 1e-15:
                break
        x = np.concatenate([q0, w * np.array([speeds[b.name] for b in self.bodies])])
        return x, np.array([u]), pv

    def summary(self) -> dict[str, Any]:
        """JSON-ready description: bodies, shafts, stages with ratio, module, centre distance."""
        speeds = self.speed_ratios()
        return {
            "name": self.name, "motor": self.motor, "load": self.load,
            "load_torque_N_m": self.load_torque,
            "torque_limit_N_m": self.torque_limit,
            "total_ratio": 1.0 / speeds[self.load],
            "bodies": [{"name": b.name, "inertia_kg_m2": b.inertia,
                        "speed_per_motor_speed": speeds[b.name]} for b in self.bodies],
            "shafts": [{"name": s.name, "bodies": list(s.bodies),
                        "stiffness_N_m_per_rad": s.stiffness,
                        "damping_N_m_s_per_rad": s.damping} for s in self.shafts],
            "stages": [{"name": m.name, "driver": m.driver, "driven": m.driven,
                        "teeth": [m.pair.pinion.teeth, m.pair.gear.teeth], "ratio": m.ratio,
                        "module_m": m.pair.pinion.module,
                        "center_distance_m": m.pair.center_distance,
                        "contact_ratio": m.pair.contact_ratio,
                        "mesh_period_rad": 2.0 * math.pi / m.pair.pinion.teeth,
                        "phase_rad": m.phase, **_helical_summary(self, m, speeds)}
                       for m in self.meshes],
        }


def _helical_summary(train: Drivetrain, m: Mesh, speeds: dict[str, float]) -> dict[str, Any]:
    """A helical stage's helical values (:meth:`HelicalPair.helical_summary`) and, for a stage on
    the motor-to-load path, the static axial mesh force under the train's load: F_a = F tan
    beta_b, F = T_L |w_load / w_driven| / r_b,driven (rigid train, no losses: the load's power
    flows through the stage). {} for a spur stage."""
    if not m.helical:
        return {}
    out = m.pair.helical_summary()
    beta_b = float(m.pair.base_helix_angle)
    if m.name in train.power_path():
        force = abs(train.load_torque * speeds[train.load] / speeds[m.driven]) / float(
            m.section.gear.base_radius)
        out["static_axial_force_N"] = force * math.tan(beta_b)
    return out


def drivetrain_from_pair(pair: Any, stiffness: Any, damping: float | None = None,
                         damping_ratio: float = 0.07, load: float = 20.0, phase: float = 0.0,
                         n_harmonics: int = 10) -> Drivetrain:
    """The one-stage train of a gear pair: bodies "1" (pinion, motor) and "2" (gear, load).

    Its :meth:`Drivetrain.system` equals :func:`gearctl.models.pair2dof` with the same arguments
    (states theta1, theta2, dtheta1, dtheta2; parameters T2, s, phi1).
    """
    try:
        J1 = float(spur_section(pair).pinion.polar_moment_of_inertia)
        J2 = float(spur_section(pair).gear.polar_moment_of_inertia)
    except AttributeError:
        raise InputError(f"'pair' must be a gearctl.geometry.GearPair (got {type(pair).__name__})"
                         ) from None
    mesh = Mesh("1", pair, "1", "2", stiffness, damping=damping, damping_ratio=damping_ratio,
                phase=phase, n_harmonics=n_harmonics)
    return Drivetrain((Body("1", J1), Body("2", J2)), (mesh,), motor="1", load="2",
                      load_torque=load, name="pair")


def derive_train(train: Drivetrain, output: str = "output-shaft", motor_speed: float = 400.0,
                 load_torque: float | None = None, *, expressions: bool = False) -> dict[str, Any]:
    """Normal form of a train's output at a steady operating point, as a JSON-ready dict.

    Parameters
    ----------
    train : Drivetrain
    output : str
        See :meth:`Drivetrain.system` (``"output-shaft"``, a body name, ``"mesh:<stage>"``).
    motor_speed : float
        Motor speed of the operating point [rad/s] (default 400).
    load_torque : float, optional
        Load T_L [N*m] (default: the train's).
    expressions : bool
        Add alpha, beta and the internal dynamics as text (long for three stages).

    Returns
    -------
    dict
        The normal form's ``summary()`` (relative degree, internal coordinates, ...) plus
        ``alpha``/``beta`` at the operating point, ``operating_point`` (motor speed, load, motor
        torque, state) and ``internal_stability`` (linearised eigenvalues, classification).
    """
    if not isinstance(train, Drivetrain):
        raise InputError(f"'train' must be a Drivetrain (got {type(train).__name__})")
    system = train.system(output)
    nf = system.normal_form()
    x, u, p = train.operating_point(system, motor_speed, load_torque)
    stab = nf.internal_stability(x, p)
    out = nf.summary()
    # the same train at each mesh's mean stiffness: a time-invariant system whose internal
    # eigenvalues are a stability statement (frozen-time values of a time-varying stiffness are
    # not: they swing with the mesh angle; a Floquet analysis is needed for those)
    import dataclasses

    mean_train = dataclasses.replace(train, meshes=tuple(
        dataclasses.replace(m, n_harmonics=0) if hasattr(m.stiffness, "fourier") else m
        for m in train.meshes))
    mean_sys = mean_train.system(output)
    xm, _, pm = mean_train.operating_point(mean_sys, motor_speed, load_torque)
    mean_stab = mean_sys.normal_form().internal_stability(xm, pm)
    out.update({
        "train": train.name, "output": output,
        "internal_stability_mean_stiffness": mean_stab.summary(),
        "state_names": system.state_names, "input_names": ["T_m"],
        "stages": [{"name": m["name"], "k_mean_N_per_m": m["k_mean"], "damping_N_s_per_m": m["c"],
                    "mesh_period_rad": m["period"], "stiffness": m["stiffness"],
                    "static_force_N": float(m["force"](x, p))}
                   for m in system.metadata["meshes"]],
        "alpha_at_operating_point": float(np.array(nf.alpha(x, p), dtype=float).reshape(-1)[0]),
        "beta_at_operating_point": float(np.array(nf.beta(x, p), dtype=float).reshape(-1)[0]),
        "operating_point": {"motor_speed_rad_per_s": float(motor_speed), "load_N_m": float(p[0]),
                            "motor_torque_N_m": float(u[0]), "x": x.tolist()},
        "internal_stability": stab.summary(),
    })
    if expressions:
        text = str(nf)
        out["expressions"] = {"text": text.split("\n", 1)[1] if "\n" in text else text}
    return out
