"""What the digital drive adds to the ideal closed loop: sampling, delay, actuator, sensors.

:class:`DriveOptions` is a frozen, validated description; every field has a unit in its name
or its docstring line and ``None`` means "ideal" (no limit, exact sensor, infinite bandwidth).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from gearctl._validate import check_in, check_int, check_positive
from gearctl.errors import InputError

__all__ = ["MEASUREMENTS", "OBSERVERS", "DriveOptions", "samples_per_step"]

#: Which shaft angles the drive measures: the motor (pinion) encoder only, or both shafts.
MEASUREMENTS = ("pinion", "both")
#: State estimators for the model-based laws.
OBSERVERS = ("none", "linear", "ekf")
#: Laws that use only the pinion angle and speed (no observer needed with the motor encoder).
PINION_ONLY_LAWS = ("baseline",)


@dataclass(frozen=True)
class DriveOptions:
    """A digital servo drive around a gearctl law.

    Attributes
    ----------
    sample_time : float
        Controller sample time Ts [s]; a whole multiple of the integration step.
    delay : int
        Computation delay in samples: 0 (the torque computed from the sample at t_k is applied at
        t_k) or 1 (applied at t_{k+1}) [-].
    torque_limit : float or None
        Saturation |T1| <= limit of the applied torque [N*m] (None: unlimited).
    torque_rate_limit : float or None
        |dT1/dt| limit of the commanded torque [N*m/s] (None: unlimited).
    current_bandwidth : float or None
        Bandwidth of the current loop, a first-order lag 1/(1 + s/(2 pi f)) [Hz] (None: ideal).
    encoder_counts : int or None
        Encoder resolution [counts/rev] (None: the exact angle is sampled). The angle read is the
        centre of the count interval (unbiased quantisation).
    encoder_noise_counts : float
        Standard deviation of white noise added to each reading [counts] (Gaussian, ``seed``).
    speed_filter_bandwidth : float or None
        With an encoder and no observer, speeds are backward differences of the readings through
        a discrete first-order low-pass of this bandwidth [Hz] (None: the raw difference).
    measure : str
        'pinion' (motor encoder only) or 'both' shafts.
    observer : str
        'none', 'linear' (constant-gain, on the model linearised at the operating speed) or
        'ekf' (discrete extended Kalman filter from the CasADi model).
    seed : int
        Seed of the encoder noise [-].
    estimate_load : bool
        The observer also estimates the load torque T2 (a fifth state, random walk) and the law
        uses that estimate instead of the load it is told (needs an observer).
    load_noise : float
        Intensity of the load's random walk in the observer's model [N*m/sqrt(s)]: the load's
        variance grows by ``load_noise^2 Ts`` per sample.
    """

    sample_time: float
    delay: int = 0
    torque_limit: float | None = None
    torque_rate_limit: float | None = None
    current_bandwidth: float | None = None
    encoder_counts: int | None = None
    encoder_noise_counts: float = 0.0
    speed_filter_bandwidth: float | None = None
    measure: str = "both"
    observer: str = "none"
    seed: int = 0
    estimate_load: bool = False
    load_noise: float = 30.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "sample_time", check_positive("sample_time", self.sample_time, "s"))
        set_(self, "delay", check_int("delay", self.delay, minimum=0, maximum=1))
        for name, unit in (("torque_limit", "N*m"), ("torque_rate_limit", "N*m/s"),
                           ("current_bandwidth", "Hz"), ("speed_filter_bandwidth", "Hz")):
            value = getattr(self, name)
            if value is not None:
                set_(self, name, check_positive(name, value, unit))
        if self.encoder_counts is not None:
            set_(self, "encoder_counts", check_int("encoder_counts", self.encoder_counts, minimum=4))
        set_(self, "encoder_noise_counts", check_positive("encoder_noise_counts",
                                                          self.encoder_noise_counts, "counts",
                                                          allow_zero=True))
        if self.encoder_noise_counts > 0 and self.encoder_counts is None:
            raise InputError("'encoder_noise_counts' needs 'encoder_counts' (noise is given in "
                             f"counts; got {self.encoder_noise_counts!r} counts and no encoder)")
        check_in("measure", self.measure, MEASUREMENTS)
        check_in("observer", self.observer, OBSERVERS)
        set_(self, "seed", check_int("seed", self.seed, minimum=0))
        if not isinstance(self.estimate_load, bool):
            raise InputError(f"'estimate_load' must be true or false (got {self.estimate_load!r})")
        set_(self, "load_noise", check_positive("load_noise", self.load_noise, "N*m/sqrt(s)"))
        if self.estimate_load and self.observer == "none":
            raise InputError("'estimate_load' needs an observer ('linear' or 'ekf'; got observer "
                             "'none')")

    def evolve(self, **changes: Any) -> DriveOptions:
        """A validated copy with ``changes``."""
        return dataclasses.replace(self, **changes)

    @property
    def ideal_sensors(self) -> bool:
        """True when the sampled states are exact (no encoder)."""
        return self.encoder_counts is None

    @property
    def encoder_step(self) -> float:
        """One encoder count [rad] (0 for exact sensors)."""
        return 0.0 if self.encoder_counts is None else 2.0 * math.pi / self.encoder_counts

    def check_law(self, law: str) -> None:
        """Refuse combinations a law cannot run with (InputError naming the fix)."""
        if law in PINION_ONLY_LAWS and self.observer != "none":
            raise InputError(f"'observer' = {self.observer!r} is not used by the {law} law (it needs "
                             "only the pinion angle and speed); use observer 'none'")
        if law not in PINION_ONLY_LAWS and self.measure == "pinion" and self.observer == "none":
            raise InputError(f"the {law} law needs the gear angle and speed: with measure 'pinion' "
                             "(motor encoder only) choose an observer ('linear' or 'ekf') or "
                             "measure 'both'")

    def summary(self) -> dict[str, Any]:
        """JSON-able description (units in the keys)."""
        return {"sample_time_s": self.sample_time, "sample_rate_Hz": 1.0 / self.sample_time,
                "delay_samples": self.delay, "torque_limit_N_m": self.torque_limit,
                "torque_rate_limit_N_m_per_s": self.torque_rate_limit,
                "current_bandwidth_Hz": self.current_bandwidth,
                "encoder_counts_per_rev": self.encoder_counts,
                "encoder_noise_counts": self.encoder_noise_counts,
                "speed_filter_bandwidth_Hz": self.speed_filter_bandwidth,
                "measure": self.measure, "observer": self.observer, "seed": self.seed,
                **({"estimate_load": True, "load_noise_N_m_per_sqrt_s": self.load_noise}
                   if self.estimate_load else {})}


def samples_per_step(sample_time: float, dt: float) -> int:
    """Integration steps per controller sample, n = Ts/dt, refusing a Ts that is not a multiple.

    Parameters
    ----------
    sample_time : float
        Ts [s].
    dt : float
        Integration step [s].
    """
    ts = check_positive("sample_time", sample_time, "s")
    dt = check_positive("dt", dt, "s")
    n = round(ts / dt)
    if n < 1 or abs(n * dt - ts) > 1e-9 * ts:
        raise InputError(f"'sample_time' must be a whole multiple of the integration step "
                         f"dt = {dt:g} s (got {ts:g} s = {ts / dt:.6g} steps)")
    return int(n)
