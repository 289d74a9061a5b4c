"""Typed results of the stages of ``gearctl run`` (what the report renders).

Every stage of :mod:`gearctl.run.pipeline` returns one of the small dataclasses below; the
pipeline keeps them in a :class:`RunResults` together with a :class:`StageRecord` per stage (status,
wall time, the type and text of a failure). Nothing is passed between stages or to the report
through string-keyed dictionaries: the report (``gearctl.report.run_report.write_run_report``)
reads these attributes.

Objects computed by gearctl (a ``GearPair``, ``MeshStiffness`` curves, ``ErrorDynamics``, a
``SimulationResult`` ...) are kept as they are (attribute types are documented), so a renderer can
draw from them; the ``summary()`` methods give the JSON-able form written to ``summary.json``
(SI values, the unit in every key).

Row statuses of simulations and verdict-matrix cells (:data:`ROW_STATUSES`):

``"ok"``
    The run reached its horizon; ``metrics`` holds every metric of
    ``SimulationResult.metrics()``.
``"diverged"``
    The integrator detected a diverging state (:class:`gearctl.errors.DivergenceError`);
    ``diagnosis`` says when and, where known, whether it is physical or numerical.
``"failed"``
    Any other error; ``diagnosis`` holds ``"<ExceptionType>: <message>"``.
``"not applicable"``
    A model outside its domain (:class:`gearctl.errors.ModelNotApplicable`, e.g. the
    energy-foundation fit for a support ratio outside Sainsot's 1.4 <= h_f <= 7); ``diagnosis``
    gives the reason. Never counted as a failure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "ROW_STATUSES",
    "STAGE_STATUSES",
    "TIE_MARGIN",
    "TRACK_POSITION_TOL_RAD",
    "TRACK_SPEED_TOL_RAD_PER_S",
    "DesignEntry",
    "DesignResult",
    "DriveRow",
    "DriveStageResult",
    "GeometryResult",
    "HarmonicsResult",
    "HarmonicsRow",
    "NormalFormOutput",
    "NormalFormResult",
    "RunResults",
    "SimulationRow",
    "SimulationStageResult",
    "StabilityStageResult",
    "StageRecord",
    "StiffnessResult",
    "VerdictCell",
    "VerdictMatrixResult",
    "tracks",
    "within_tie",
]

#: Statuses of one simulation row or verdict-matrix cell.
ROW_STATUSES = ("ok", "diverged", "failed", "not applicable")
#: Statuses of one stage.
STAGE_STATUSES = ("ok", "failed", "skipped", "not requested", "interrupted", "pending")

#: "A law tracks" (CONTRACTS.md): |mean gear position error| in the steady window at most this [rad] ...
TRACK_POSITION_TOL_RAD = 0.05
#: ... and |mean gear speed error| in the steady window at most this [rad/s] (and status ok).
TRACK_SPEED_TOL_RAD_PER_S = 0.1


def tracks(status: str, metrics: dict[str, Any]) -> bool | None:
    """Whether a run tracks its reference (the shared definition of CONTRACTS.md).

    Parameters
    ----------
    status : str
        Row status (:data:`ROW_STATUSES`).
    metrics : dict
        ``SimulationResult.metrics()`` of the run.

    Returns
    -------
    bool or None
        True when the status is ``"ok"``, ``|gear_tracking_error_steady_mean_rad| <= 0.05 rad`` and
        ``|gear_speed_error_steady_mean_rad_per_s| <= 0.1 rad/s``; False otherwise; None when the
        run is ok but a key is missing or not finite (cannot tell).
    """
    if status != "ok":
        return False
    pos = metrics.get("gear_tracking_error_steady_mean_rad")
    spd = metrics.get("gear_speed_error_steady_mean_rad_per_s")
    if pos is None or spd is None:
        return None
    try:
        pos, spd = float(pos), float(spd)
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(pos) and math.isfinite(spd)):
        return None
    return abs(pos) <= TRACK_POSITION_TOL_RAD and abs(spd) <= TRACK_SPEED_TOL_RAD_PER_S


# =============================================================================================
# bookkeeping
# =============================================================================================
@dataclass
class StageRecord:
    """What happened in one stage.

    Attributes
    ----------
    name : str
        Key of the stage (``"stiffness"``).
    title : str
        Heading (``"Mesh stiffness"``).
    status : str
        One of :data:`STAGE_STATUSES`: ``"ok"``; ``"failed"`` (an exception, see ``error_type``);
        ``"skipped"`` (a stage it needs did not succeed); ``"not requested"`` (not in ``--only``);
        ``"interrupted"`` (Ctrl-C; a partial result may still be in ``result``); ``"pending"``.
    seconds : float
        Wall time [s].
    error_type : str
        Class name of the exception that failed the stage (``""`` when none).
    message : str
        Why it failed, was skipped or interrupted (``""`` when ok).
    traceback : str
        Short traceback of a failure (for the report's details).
    notes : list of str
        Remarks of a stage (warnings raised during it, settings it changed).
    result : object or None
        The stage's typed result (one of the ``*Result`` classes below) or None.
    """

    name: str
    title: str
    status: str = "pending"
    seconds: float = 0.0
    error_type: str = ""
    message: str = ""
    traceback: str = ""
    notes: list[str] = field(default_factory=list)
    result: Any = None

    @property
    def ok(self) -> bool:
        """True when the stage succeeded."""
        return self.status == "ok"

    def summary(self) -> dict[str, Any]:
        """JSON-able form (without the result)."""
        return {"name": self.name, "title": self.title, "status": self.status,
                "wall_time_s": self.seconds, "error_type": self.error_type,
                "message": self.message, "notes": list(self.notes)}


# =============================================================================================
# stage results
# =============================================================================================
@dataclass
class GeometryResult:
    """Stage ``geometry``: the gear pair.

    Attributes
    ----------
    pair : gearctl.geometry.GearPair
        The pair described by ``[pair]`` and ``[material]``.
    summary_data : dict
        ``pair.summary()`` (SI, unit in every key), also written to ``geometry.json``.
    """

    pair: Any
    summary_data: dict[str, Any]

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``geometry.json``)."""
        return dict(self.summary_data)


#: Relative gap in gear-speed ripple (p2p) below which the two smoothest laws that track *tie*
#: [-]: no winner is declared for that condition (:func:`gearctl.run.verdict.ties`), and the per-case
#: sentences of the simulation stage say so. Why 2 %: one condition of the default run (FE plant,
#: zeta 0.12, scale 0.9) ranked the baseline 1.0 % ahead of the gear law with RK4 at the cells'
#: former stable step and the gear law 0.44 % ahead with the adaptive integrator; the adaptive
#: integrator is within 1.4e-3 of a tight reference in every headline metric measured, RK4 at
#: 1 us within 1.1 % (docs/simulation.md, the integrator study) and within 1.6 % of the adaptive
#: ripple over the 81 verdict cells: together under 2 %, so no law wins under one integrator and
#: loses under the other (docs/running.md, Ties).
TIE_MARGIN = 0.02


def within_tie(value: float, best: float, margin: float = TIE_MARGIN) -> bool:
    """Whether a ripple ``value`` is within ``margin`` (relative) of the smallest, ``best``: the
    one tie test of the verdict matrix and the per-case sentences."""
    return value - best <= margin * abs(best)


@dataclass
class StiffnessResult:
    """Stage ``stiffness``: k(theta) of every model computed.

    Attributes
    ----------
    curves : dict of str to gearctl.stiffness.MeshStiffness
        Model name -> curve over one mesh period (``.theta`` [rad], ``.k`` [N/m]).
    summaries : dict of str to dict
        Model name -> ``MeshStiffness.summary()`` (``k_mean_N_per_m`` ...).
    failures : dict of str to str
        Model -> ``"<ExceptionType>: <message>"`` of a model that failed.
    not_applicable : dict of str to str
        Model -> reason, for a model outside its domain (``ModelNotApplicable``).
    plant_model : str
        Stiffness model of the simulated (true) plant.
    controller_model : str
        Stiffness model the controllers know.
    fe_included : bool
        Whether the FE model was computed in this run.
    fe_reason : str
        Why FE was (not) included (``stiffness.fe`` and, for ``"auto"``, the package property
        that decided it -- never the cache state).
    """

    curves: dict[str, Any]
    summaries: dict[str, dict[str, Any]]
    failures: dict[str, str] = field(default_factory=dict)
    not_applicable: dict[str, str] = field(default_factory=dict)
    plant_model: str = ""
    controller_model: str = ""
    fe_included: bool = False
    fe_reason: str = ""

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``stiffness.json``)."""
        return {"models": dict(self.summaries), "failed": dict(self.failures),
                "not_applicable": dict(self.not_applicable), "plant_model": self.plant_model,
                "controller_model": self.controller_model, "fe_included": self.fe_included,
                "fe_reason": self.fe_reason}


@dataclass
class HarmonicsRow:
    """Fourier series of one stiffness model.

    Attributes
    ----------
    model : str
    mean : float
        Mean stiffness k0 [N/m].
    amplitudes : list of float
        |k_i| of harmonics 1..N of the mesh frequency [N/m].
    phases : list of float
        Phases of harmonics 1..N [rad].
    rms_error_rel : dict of int to float
        Number of harmonics -> RMS reconstruction error / mean stiffness [-].
    """

    model: str
    mean: float
    amplitudes: list[float]
    phases: list[float]
    rms_error_rel: dict[int, float]

    def summary(self) -> dict[str, Any]:
        """JSON-able form."""
        return {"mean_N_per_m": self.mean, "amplitudes_N_per_m": list(self.amplitudes),
                "phases_rad": list(self.phases),
                "rms_error_rel_by_harmonics": {str(k): v for k, v in self.rms_error_rel.items()}}


@dataclass
class HarmonicsResult:
    """Stage ``harmonics``: Fourier series of every stiffness curve (thesis Figs. 7.1-7.2).

    Attributes
    ----------
    n_harmonics : int
        ``stiffness.harmonics``.
    rows : dict of str to HarmonicsRow
        Model -> its series.
    series : dict of str to object
        Model -> the ``FourierSeries`` object (``.evaluate(theta)``) for drawing reconstructions.
    """

    n_harmonics: int
    rows: dict[str, HarmonicsRow]
    series: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``harmonics.json``)."""
        return {"n_harmonics": self.n_harmonics,
                "models": {m: r.summary() for m, r in self.rows.items()}}


@dataclass
class NormalFormOutput:
    """The Byrnes-Isidori normal form for one output (pinion or gear angle).

    Attributes
    ----------
    output : str
        ``"pinion"`` or ``"gear"``.
    relative_degree : int
    normal_form : gearctl.symbolic.underactuated.NormalForm
        The symbolic object (alpha, beta, internal dynamics as SymPy expressions), for rendering.
    text : str
        Plain-text form (``str(normal_form)``).
    eigenvalues : list of complex
        Eigenvalues of the linearised internal (zero) dynamics at the operating point [1/s]
        (empty when there are none or they could not be computed).
    classification : str
        ``"stable"``, ``"unstable"``, ``"marginal"``, ``"none"`` (relative degree = order) or
        ``""`` (could not be computed: see ``stability_error``).
    stability_error : str
        ``"<ExceptionType>: <message>"`` when the internal stability analysis failed.
    operating_point : list of float
        The state it was linearised at (final reference speed, nominal load).
    """

    output: str
    relative_degree: int
    normal_form: Any
    text: str
    eigenvalues: list[complex] = field(default_factory=list)
    classification: str = ""
    stability_error: str = ""
    operating_point: list[float] = field(default_factory=list)

    @property
    def fastest_mode(self) -> float:
        """Largest |eigenvalue| of the internal dynamics [1/s] (0 when none)."""
        return max((abs(z) for z in self.eigenvalues), default=0.0)

    def summary(self) -> dict[str, Any]:
        """JSON-able form."""
        return {"relative_degree": self.relative_degree, "text": self.text,
                "eigenvalues_real_per_s": [float(z.real) for z in self.eigenvalues],
                "eigenvalues_imag_rad_per_s": [float(z.imag) for z in self.eigenvalues],
                "classification": self.classification, "stability_error": self.stability_error,
                "operating_point": list(self.operating_point)}


@dataclass
class NormalFormResult:
    """Stage ``normal_form``: the 2-DOF model's normal form for the pinion and the gear output.

    Attributes
    ----------
    outputs : dict of str to NormalFormOutput
        ``"pinion"`` and ``"gear"``.
    controller_model : str
        The stiffness model the symbolic laws were derived with.
    damping_ratio : float
        Mesh damping ratio of the model [-].
    operating_speed : float
        Pinion speed of the operating point [rad/s].
    """

    outputs: dict[str, NormalFormOutput]
    controller_model: str = ""
    damping_ratio: float = math.nan
    operating_speed: float = math.nan

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``normal_form.json``)."""
        return {"controller_model": self.controller_model, "damping_ratio": self.damping_ratio,
                "operating_speed_rad_per_s": self.operating_speed,
                "outputs": {k: v.summary() for k, v in self.outputs.items()}}


@dataclass
class DesignEntry:
    """One error-dynamics design.

    Attributes
    ----------
    label : str
        Human label (``"configured (Kp = 40, Ki = 4)"``).
    role : str
        ``"configured"`` (the config's gains), ``"better"`` (the recommended PI design, r = 2) or
        ``"better-gear"`` (the recommended design for the gear law).
    design : gearctl.design.ErrorDynamics
        The design object (``.poles()``, ``.impulse(t)``, ``.frequency_response(w)``).
    summary_data : dict
        ``design.summary(speed, teeth)`` (poles, zeta, settling time ...).
    """

    label: str
    role: str
    design: Any
    summary_data: dict[str, Any]

    @property
    def gains(self) -> tuple[float, ...]:
        """The design's gains (K0..K_(r-1)), or (Kp, Ki) of a PI design."""
        g = getattr(self.design, "gains", None)
        if g is not None:
            return tuple(float(v) for v in g)
        return (float(self.design.kp), float(self.design.ki))


@dataclass
class DesignResult:
    """Stage ``design``: the configured gains beside the recommended designs.

    Attributes
    ----------
    designs : list of DesignEntry
        The configured design first.
    speed : float
        Operating pinion speed of the mesh-frequency checks [rad/s].
    teeth : int
        Pinion tooth count (mesh frequency = teeth * speed).
    rationale : str
        Why the recommended design was chosen (``""`` when there is none).
    kp_sweep : object or None
        Impulse responses over a Kp sweep (thesis Fig. 5.8; ``.plot()``).
    surface, surface_wide : object or None
        Gain surfaces over the configured window and a wide log window (thesis Fig. 5.10).
    notes : list of str
    """

    designs: list[DesignEntry]
    speed: float
    teeth: int
    rationale: str = ""
    kp_sweep: Any = None
    surface: Any = None
    surface_wide: Any = None
    notes: list[str] = field(default_factory=list)

    def entry(self, role: str) -> DesignEntry | None:
        """The design of ``role`` (``"configured"``, ``"better"``, ``"better-gear"``) or None."""
        return next((d for d in self.designs if d.role == role), None)

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``design.json``)."""
        return {"designs": {d.label: dict(d.summary_data, role=d.role) for d in self.designs},
                "rationale": self.rationale, "speed_rad_per_s": self.speed, "teeth": self.teeth}


@dataclass
class SimulationRow:
    """One closed-loop run of the simulation stage (a load case x a controller and its gains).

    Attributes
    ----------
    case : int
        Thesis load case 1, 2 or 3.
    label : str
        Row label: the law's name for the configured gains, or e.g. ``"gear, K 1.2e+04 ..."`` for
        the recommended ones.
    law : str
        ``"baseline"``, ``"pinion"`` or ``"gear"``.
    gains : tuple of float
        The error-dynamics gains the law used (empty: the law's defaults from kp, ki).
    kp, ki : float
        The PI gains of the config row [1/s], [1/s^2].
    status : str
        One of :data:`ROW_STATUSES`.
    diagnosis : str
        Why a row is not ok (the divergence time and its kind, the exception text); ``""``.
    error_type : str
        Exception class name of a row that is not ok.
    metrics : dict of str to float
        ``SimulationResult.metrics()`` of an ok row (SI, unit in each key); empty otherwise.
    result : gearctl.sim.result.SimulationResult or None
        The signals of an ok row (for figures); None otherwise.
    from_cache : bool
        Loaded from the result cache.
    divergence_time : float
        Time of a divergence [s] (NaN otherwise).
    file : str
        Path of the row's ``.npz`` relative to the output directory (``""`` when none).
    """

    case: int
    label: str
    law: str
    gains: tuple[float, ...] = ()
    kp: float = math.nan
    ki: float = math.nan
    status: str = "ok"
    diagnosis: str = ""
    error_type: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    result: Any = None
    from_cache: bool = False
    divergence_time: float = math.nan
    file: str = ""

    @property
    def tracks(self) -> bool | None:
        """Whether the run tracks (:func:`tracks`)."""
        return tracks(self.status, self.metrics)

    def summary(self) -> dict[str, Any]:
        """JSON-able row (metrics flattened into the row)."""
        out: dict[str, Any] = {"case": self.case, "controller": self.label, "law": self.law,
                               "gains": list(self.gains), "kp": self.kp, "ki": self.ki,
                               "status": self.status, "diagnosis": self.diagnosis,
                               "error_type": self.error_type, "from_cache": self.from_cache,
                               "divergence_time_s": self.divergence_time, "file": self.file,
                               "tracks": self.tracks}
        out.update({k: v for k, v in self.metrics.items() if not isinstance(v, (dict, list))})
        return out


@dataclass
class SimulationStageResult:
    """Stage ``simulation``: ``simulation.cases`` x ``controller.laws`` (+ recommended gains).

    Attributes
    ----------
    rows : list of SimulationRow
        In task order (only the rows that finished when the run was interrupted).
    plant_model, controller_model : str
        Stiffness models of the true plant and of the controllers.
    method : str
        Integrator (``"rk4"`` or ``"auto"``).
    dt : float
        RK4 step used [s] (after the step check).
    t_end : float
        Horizon of each run [s].
    output_rate : float
        Storage rate [Hz] (the metrics are computed at the full integration rate).
    damping_ratio : float
        Mesh damping ratio of plant and controller [-].
    best_by_case : dict of int to str
        Case -> label of the smoothest row *that tracks* (absent when none tracks).
    verdict : list of str
        One sentence per case.
    interrupted : bool
        Ctrl-C stopped the stage; ``rows`` holds what finished.
    quick : bool
        ``--quick``: short horizons; the numbers check the layout, they are not results.
    """

    rows: list[SimulationRow]
    plant_model: str = ""
    controller_model: str = ""
    method: str = ""
    dt: float = math.nan
    t_end: float = math.nan
    output_rate: float = math.nan
    damping_ratio: float = math.nan
    best_by_case: dict[int, str] = field(default_factory=dict)
    verdict: list[str] = field(default_factory=list)
    interrupted: bool = False
    quick: bool = False

    def by_case(self, case: int) -> list[SimulationRow]:
        """The rows of load case ``case``."""
        return [r for r in self.rows if r.case == case]

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``simulation.json``; ``summary.json`` ``headline``)."""
        return {"rows": [r.summary() for r in self.rows], "plant_model": self.plant_model,
                "controller_model": self.controller_model, "method": self.method, "dt_s": self.dt,
                "t_end_s": self.t_end, "output_rate_Hz": self.output_rate,
                "damping_ratio": self.damping_ratio,
                "best_by_case": {str(k): v for k, v in self.best_by_case.items()},
                "verdict": list(self.verdict), "interrupted": self.interrupted, "quick": self.quick}


@dataclass
class VerdictCell:
    """One cell of the verdict matrix: case 1 with one law on one plant.

    Attributes
    ----------
    plant_model : str
        Stiffness model of the simulated plant (the controller knows the same model, scaled).
    damping_ratio : float
        Mesh damping ratio of plant and controller [-].
    stiffness_scale : float
        Controller-plant mismatch: the controller's stiffness = scale x the plant's [-].
    controller : str
        Law name.
    status : str
        One of :data:`ROW_STATUSES`.
    diagnosis : str
        Reason of a cell that is not ok.
    error_type : str
    metrics : dict of str to float
        ``SimulationResult.metrics()`` of an ok cell.
    from_cache : bool
    """

    plant_model: str
    damping_ratio: float
    stiffness_scale: float
    controller: str
    status: str = "ok"
    diagnosis: str = ""
    error_type: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    from_cache: bool = False
    #: The law asks for a peak |T1| above ``[drive] torque_limit`` (never the winner of its cell).
    exceeds_torque_limit: bool = False

    @property
    def tracks(self) -> bool | None:
        """Whether the cell tracks (:func:`tracks`)."""
        return tracks(self.status, self.metrics)

    @property
    def ripple(self) -> float:
        """Gear-speed ripple peak-to-peak [rad/s] (NaN when not ok)."""
        return float(self.metrics.get("gear_speed_ripple_p2p_rad_per_s", math.nan))

    @property
    def conditions(self) -> tuple[str, float, float]:
        """(plant_model, damping_ratio, stiffness_scale): the condition the laws compete in."""
        return (self.plant_model, self.damping_ratio, self.stiffness_scale)

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` ``verdict_matrix`` row."""
        t = self.tracks
        return {"plant_model": self.plant_model, "damping_ratio": self.damping_ratio,
                "stiffness_scale": self.stiffness_scale, "controller": self.controller,
                "status": self.status,
                "gear_speed_ripple_p2p_rad_per_s": self.metrics.get(
                    "gear_speed_ripple_p2p_rad_per_s", math.nan) if self.status == "ok" else None,
                "gear_speed_error_steady_mean_rad_per_s": self.metrics.get(
                    "gear_speed_error_steady_mean_rad_per_s", math.nan)
                if self.status == "ok" else None,
                "gear_tracking_error_steady_mean_rad": self.metrics.get(
                    "gear_tracking_error_steady_mean_rad", math.nan) if self.status == "ok" else None,
                "tracks": "yes" if t else ("no" if t is False else "unknown"),
                "diagnosis": self.diagnosis,
                "exceeds_torque_limit": self.exceeds_torque_limit}


@dataclass
class VerdictMatrixResult:
    """Stage ``verdict``: the case-1 headline over plant model x damping ratio x stiffness scale.

    Attributes
    ----------
    cells : list of VerdictCell
        Every (plant_model, damping_ratio, stiffness_scale, controller) that finished.
    plant_models : list of str
        Plant stiffness models of the matrix (FE only when available, see the stiffness stage).
    damping_ratios : list of float
    stiffness_scales : list of float
    controllers : list of str
    t_end : float
        Horizon of each cell [s].
    dt : float
        RK4 step of each cell [s] (a cell may use a smaller one, see ``notes``).
    run_up : str
        How the reference was shortened (e.g. ``"run-up 4x faster: 400 rad/s at 0.75 s"``).
    steady_start : float
        Start of the steady window [s] (end of the run-up plus the settling time).
    winners : dict of tuple to str or None
        (plant_model, damping_ratio, stiffness_scale) -> smoothest law among those that track
        (None when no law tracks in that condition).
    ties : dict of tuple to list of str
        Conditions whose smoothest laws are within ``tie_margin`` of each other -> those laws,
        smoothest first (:func:`gearctl.run.verdict.ties`); such a condition has no winner in
        :meth:`win_counts` (key ``"tie"``) or in the headline.
    tie_margin : float
        Relative ripple gap below which two laws tie [-].
    headline : str
        The sentence: which law is smoothest, under which conditions, how the cells split.
    interrupted : bool
        Ctrl-C stopped the stage; ``cells`` holds what finished.
    quick : bool
        ``--quick``: a reduced matrix on short horizons (a layout check, not a result).
    notes : list of str
    """

    cells: list[VerdictCell]
    plant_models: list[str]
    damping_ratios: list[float]
    stiffness_scales: list[float]
    controllers: list[str]
    t_end: float = math.nan
    dt: float = math.nan
    run_up: str = ""
    steady_start: float = math.nan
    winners: dict[tuple[str, float, float], str | None] = field(default_factory=dict)
    headline: str = ""
    interrupted: bool = False
    quick: bool = False
    notes: list[str] = field(default_factory=list)
    ties: dict[tuple[str, float, float], list[str]] = field(default_factory=dict)
    tie_margin: float = 0.0

    def cell(self, plant_model: str, damping_ratio: float, stiffness_scale: float,
             controller: str) -> VerdictCell | None:
        """The cell of these conditions and law, or None."""
        for c in self.cells:
            if (c.plant_model, c.controller) == (plant_model, controller) and math.isclose(
                    c.damping_ratio, damping_ratio) and math.isclose(c.stiffness_scale, stiffness_scale):
                return c
        return None

    def win_counts(self) -> dict[str, int]:
        """Law -> number of conditions in which it is the smoothest law that tracks
        (key ``"none"``: conditions where no law tracks; ``"tie"``: conditions whose smoothest
        laws are within ``tie_margin`` of each other, see ``ties``)."""
        out: dict[str, int] = {}
        for cond, w in self.winners.items():
            key = "tie" if cond in self.ties else (w if w is not None else "none")
            out[key] = out.get(key, 0) + 1
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``summary.json`` ``verdict_matrix`` is ``summary()["rows"]``)."""
        return {"rows": [c.summary() for c in self.cells], "plant_models": list(self.plant_models),
                "damping_ratios": list(self.damping_ratios),
                "stiffness_scales": list(self.stiffness_scales), "controllers": list(self.controllers),
                "t_end_s": self.t_end, "dt_s": self.dt, "run_up": self.run_up,
                "steady_start_s": self.steady_start,
                "winners": [{"plant_model": k[0], "damping_ratio": k[1], "stiffness_scale": k[2],
                             "smoothest_tracking_law": v, "tied_laws": list(self.ties.get(k, []))}
                            for k, v in self.winners.items()],
                "win_counts": self.win_counts(), "tie_margin": self.tie_margin,
                "headline": self.headline,
                "interrupted": self.interrupted, "quick": self.quick, "notes": list(self.notes)}


@dataclass
class StabilityStageResult:
    """Stage ``stability``: Floquet stability chart of a law over pinion speed (gearctl.stability).

    Attributes
    ----------
    controller : str
        The law analysed.
    chart : gearctl.stability.StabilityChart or None
        The chart (``.unstable_bands()``, ``.summary()``, ``.plot(ax, run_up=...)``).
    speeds : list of float
        Pinion speeds scanned [rad/s].
    damping_ratios, stiffness_scales : list of float
        The chart's other axes.
    plant_model : str
    summary_data : dict
        ``chart.summary()`` (``unstable_bands_rad_per_s``, ``max_growth_rate_per_s``,
        ``speed_at_max_growth_rad_per_s``).
    """

    controller: str
    chart: Any
    speeds: list[float]
    damping_ratios: list[float] = field(default_factory=list)
    stiffness_scales: list[float] = field(default_factory=list)
    plant_model: str = ""
    summary_data: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-able form."""
        return {"controller": self.controller, "plant_model": self.plant_model,
                "speeds_rad_per_s": [self.speeds[0], self.speeds[-1], len(self.speeds)]
                if self.speeds else [],
                "damping_ratios": list(self.damping_ratios),
                "stiffness_scales": list(self.stiffness_scales), **self.summary_data}


@dataclass
class DriveRow:
    """One law of the drive stage: case 1 through the sampled-data loop (gearctl.drive.sampled).

    Attributes
    ----------
    law : str
        ``"baseline"``, ``"pinion"``, ``"gear"`` ...
    status : str
        One of :data:`ROW_STATUSES`.
    diagnosis, error_type : str
        Why a row is not ok (``""`` when ok).
    observer : str
        The observer the law ran with (the baseline always runs with ``"none"``).
    metrics : dict of str to float
        ``SampledResult.summary()`` without the nested drive options (SI, unit in each key):
        ``gear_speed_ripple_p2p_rad_per_s``, ``gear_tracking_error_steady_mean_rad``,
        ``peak_input_torque_N_m``, ``peak_requested_torque_N_m``, ``exceeds_torque_limit``,
        ``saturation_time_s`` ...
    divergence_time : float
        Time of a divergence [s] (NaN otherwise).
    """

    law: str
    status: str = "ok"
    diagnosis: str = ""
    error_type: str = ""
    observer: str = "none"
    metrics: dict[str, Any] = field(default_factory=dict)
    divergence_time: float = math.nan

    @property
    def tracks(self) -> bool | None:
        """Whether the run tracks (:func:`tracks`)."""
        return tracks(self.status, self.metrics)

    @property
    def exceeds_torque_limit(self) -> bool:
        """The law asked for more torque than ``drive.torque_limit`` at some sample."""
        return bool(self.metrics.get("exceeds_torque_limit", False))

    def summary(self) -> dict[str, Any]:
        """JSON-able row (metrics flattened into the row)."""
        out: dict[str, Any] = {"law": self.law, "status": self.status, "diagnosis": self.diagnosis,
                               "error_type": self.error_type, "observer": self.observer,
                               "divergence_time_s": self.divergence_time, "tracks": self.tracks}
        out.update({k: v for k, v in self.metrics.items() if not isinstance(v, (dict, list))})
        return out


@dataclass
class DriveStageResult:
    """Stage ``drive``: load case 1 of every configured law under the ``[drive]`` table.

    Attributes
    ----------
    rows : list of DriveRow
        In ``controller.laws`` order (only those that finished when interrupted).
    options : dict
        ``DriveOptions.summary()`` of the table (units in the keys).
    case : int
        The load case simulated (1).
    dt, t_end : float
        RK4 step and horizon [s].
    interrupted, quick : bool
        Ctrl-C kept the finished rows; ``--quick`` short horizon (a layout check, not results).
    """

    rows: list[DriveRow]
    options: dict[str, Any] = field(default_factory=dict)
    case: int = 1
    dt: float = math.nan
    t_end: float = math.nan
    interrupted: bool = False
    quick: bool = False
    #: ``[drive_study]``: :func:`gearctl.drive.study.lowest_rates`'s result (grid, refine,
    #: table, settings) plus ``"interrupted"``; None without the table.
    study: dict[str, Any] | None = None

    @property
    def over_limit(self) -> list[str]:
        """Laws that asked for more than the torque limit."""
        return [r.law for r in self.rows if r.exceeds_torque_limit]

    def summary(self) -> dict[str, Any]:
        """JSON-able form (``drive.json``; ``summary.json`` ``drive``)."""
        return {"rows": [r.summary() for r in self.rows], "options": dict(self.options),
                "case": self.case, "dt_s": self.dt, "t_end_s": self.t_end,
                "exceeds_torque_limit": self.over_limit, "interrupted": self.interrupted,
                "quick": self.quick,
                **({"study": self.study} if self.study is not None else {})}


# =============================================================================================
# the whole run
# =============================================================================================
@dataclass
class RunResults:
    """Everything one ``gearctl run`` produced: the report is rendered from this alone.

    Attributes
    ----------
    config : gearctl.config.RunConfig
        The configuration used (``--quick`` already applied).
    stages : dict of str to StageRecord
        Stage name -> record, in pipeline order (``record.result`` is the typed result).
    out_dir : pathlib.Path
        Output directory.
    quick : bool
        ``--quick`` mode: a layout check with short horizons, not results.
    interrupted : bool
        Ctrl-C stopped the run (the finished stages and rows are kept).
    versions : dict of str to str
        gearctl, Python and dependency versions.
    config_hash : str
        SHA-256 of the canonical JSON of the configuration (the same config -> the same hash).
    started : float
        ``time.time()`` at the start [s since the epoch].
    files : list of pathlib.Path
        Files written into ``out_dir`` so far.
    """

    config: Any
    stages: dict[str, StageRecord]
    out_dir: Any = None
    quick: bool = False
    interrupted: bool = False
    versions: dict[str, str] = field(default_factory=dict)
    config_hash: str = ""
    started: float = 0.0
    files: list[Any] = field(default_factory=list)

    @property
    def timings(self) -> dict[str, float]:
        """Stage name -> wall time [s]."""
        return {name: rec.seconds for name, rec in self.stages.items()}

    def result(self, stage: str) -> Any:
        """The typed result of ``stage`` (None when it did not run or failed without one)."""
        rec = self.stages.get(stage)
        return rec.result if rec is not None else None

    @property
    def geometry(self) -> GeometryResult | None:
        """Result of the geometry stage."""
        return self.result("geometry")

    @property
    def stiffness(self) -> StiffnessResult | None:
        """Result of the stiffness stage."""
        return self.result("stiffness")

    @property
    def harmonics(self) -> HarmonicsResult | None:
        """Result of the harmonics stage."""
        return self.result("harmonics")

    @property
    def normal_form(self) -> NormalFormResult | None:
        """Result of the normal-form stage."""
        return self.result("normal_form")

    @property
    def design(self) -> DesignResult | None:
        """Result of the design stage."""
        return self.result("design")

    @property
    def simulation(self) -> SimulationStageResult | None:
        """Result of the simulation stage."""
        return self.result("simulation")

    @property
    def verdict(self) -> VerdictMatrixResult | None:
        """Result of the verdict-matrix stage."""
        return self.result("verdict")

    @property
    def stability(self) -> StabilityStageResult | None:
        """Result of the stability stage."""
        return self.result("stability")

    @property
    def ok(self) -> bool:
        """Every stage that was requested succeeded."""
        return all(r.status in ("ok", "not requested") for r in self.stages.values())
