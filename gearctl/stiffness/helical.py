"""Mesh stiffness of helical pairs by the slicing method (issue 14 point 4).

The face width b is cut into ``n_slices`` thin transverse slices. Slice i (centre at axial
position y_i = (i + 1/2) b / n) is a spur pair with the *transverse* section of the helical pair
(:attr:`HelicalPair.transverse <gearctl.geometry.HelicalPair.transverse>`) and face width b / n;
the helix staggers the slices: the contact lines are inclined at the base helix angle beta_b in
the plane of action, so slice i meets the same contact state y_i tan(beta_b) further along the
transverse line of action, i.e. at pinion angle theta + y_i tan(beta_b) / r_b1. The slices act
in parallel::

    k(theta) = sum_i k_spur(theta + y_i tan(beta_b) / r_b1; b / n)
             = (1/n) sum_i k_spur(theta + (i + 1/2) eps_beta T / n; b)

(every spur model here is linear in the face width), T the mesh period and eps_beta =
b tan(beta_b) / p_bt the overlap ratio. The helical curve is the spur curve averaged over a window
of eps_beta mesh periods: its mean equals the spur mean exactly, its ripple falls as eps_beta
grows and vanishes for integer eps_beta (an average over whole periods), which is ISO 6336's and
the literature's reason to prefer eps_beta >= 1. As beta -> 0 it tends to the spur curve.

What the slicing neglects (stated, not modelled): the coupling of neighbouring slices through the
tooth (a real tooth is a plate: a loaded slice drags its neighbours, which smooths the load
along the contact line and stiffens short contact lines at the tooth corners), the axial force
component F tan(beta_b) and the different normal-section thickness of an inclined tooth. k is
along the transverse line of action (the displacement r_b1 theta_1 - r_b2 theta_2 of the
torsional models).

Models per slice: ``"energy"``, ``"energy-foundation"`` (the analytical spur models evaluated
exactly at the staggered angles) and ``"fe"``: the plane FE model of the transverse section,
whose 2-D plane-strain idealisation of a slice holds where the tooth is long against its height
and the helix moderate; it does **not** hold for the three-dimensional effects above (corner
contact, plate coupling, axial load), which need a 3-D model. ``"iso6336"`` gives ISO's constant
c_gamma_alpha b (ISO 6336-1 states no curve for helical gears).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gearctl._validate import check_in, check_int
from gearctl.errors import InputError
from gearctl.geometry import HelicalPair
from gearctl.registry import STIFFNESS_MODELS
from gearctl.stiffness.result import MeshStiffness

__all__ = ["DEFAULT_SLICES", "HELICAL_MODELS", "helical_mesh_stiffness"]

#: Slices across the face width (the discretisation error of the window average ~ jump / n).
DEFAULT_SLICES = 64
#: Grid of the transverse section's analytical curve that the slices interpolate.
SECTION_POINTS = 4000
#: Models the slicing method accepts: every registered stiffness model (each slice is a transverse
#: spur section, which any model can evaluate); a live view of the registry.
HELICAL_MODELS = STIFFNESS_MODELS.live_names()


def slice_offsets(pair: HelicalPair, n_slices: int) -> np.ndarray:
    """Pinion-angle offsets y_i tan(beta_b) / r_b1 of the slice centres [rad], shape (n,)."""
    y = (np.arange(n_slices) + 0.5) * (pair.face_width / n_slices)
    return y * math.tan(pair.base_helix_angle) / pair.transverse.pinion.base_radius


def helical_mesh_stiffness(pair: HelicalPair, model: str = "energy", n_points: int | None = None,
                           *, n_slices: int = DEFAULT_SLICES, **opts: Any) -> MeshStiffness:
    """Mesh stiffness k(theta) of a helical pair by the slicing method.

    Parameters
    ----------
    pair : HelicalPair
        The helical pair.
    model : {"energy", "energy-foundation", "iso6336", "fe"}
        Spur model of one transverse slice (``iso6336``: ISO's helical c_gamma_alpha b, constant).
    n_points : int, optional
        Uniform pinion angles over one mesh period (default 1,000; ``fe``: its positions).
    n_slices : int
        Slices across the face width, in [1, 4000].
    **opts
        Options of the slice model (as :func:`gearctl.stiffness.mesh_stiffness`).

    Returns
    -------
    MeshStiffness
        ``pair`` is the transverse :class:`~gearctl.geometry.GearPair` (its base radii, period and
        contact ratio are those of the transverse section); ``info`` carries ``helix_angle_rad``,
        ``overlap_ratio``, ``total_contact_ratio``, ``n_slices`` and ``slice_model``.
    """
    from gearctl.stiffness import mesh_stiffness
    from gearctl.stiffness.energy import DEFAULT_POINTS, uniform_grid

    if not isinstance(pair, HelicalPair):
        raise InputError(f"'pair' must be a gearctl HelicalPair (got {type(pair).__name__})")
    check_in("model", model, HELICAL_MODELS)
    n_slices = check_int("n_slices", n_slices, minimum=1, maximum=4000)
    spur = pair.transverse
    info = {"helix_angle_rad": pair.helix_angle, "base_helix_angle_rad": pair.base_helix_angle,
            "overlap_ratio": pair.overlap_ratio, "total_contact_ratio": pair.total_contact_ratio,
            "transverse_contact_ratio": pair.transverse_contact_ratio,
            "normal_module_m": pair.pinion.module, "transverse_module_m": pair.pinion.transverse_module,
            "normal_pressure_angle_rad": pair.pinion.pressure_angle,
            "transverse_pressure_angle_rad": pair.pinion.transverse_pressure_angle,
            "pinion_hand": pair.pinion.hand, "gear_hand": pair.gear.hand,
            "n_slices": n_slices, "slice_model": model, "method": "slicing"}
    if model == "iso6336":
        from gearctl.stiffness.iso6336 import iso6336_stiffness

        iso_opts = {k: v for k, v in opts.items() if k in ("load_per_width", "web_thickness",
                                                              "rim_thickness")}
        iso = iso6336_stiffness(pair, **iso_opts)
        grid = uniform_grid(spur.mesh_period, n_points or DEFAULT_POINTS)
        info.update(iso.summary())
        info["method"] = "ISO 6336-1 Method B (constant c_gamma_alpha b)"
        info["n_slices"] = None
        return MeshStiffness(pair=spur, model="iso6336", theta=grid,
                             k=np.full(grid.shape, iso.c_gamma_alpha_N_per_m), period=spur.mesh_period,
                             breaks=(), info=info)
    offsets = slice_offsets(pair, n_slices)
    period = spur.mesh_period
    if model == "fe":
        base = mesh_stiffness(spur, "fe", **opts)
        grid = base.theta
        info["fe_positions"] = int(grid.size)
    else:
        grid = uniform_grid(period, n_points or DEFAULT_POINTS)
        # the section's curve on a fine grid, evaluated piecewise (exact jumps at the contact
        # changes, linear in between: < 1e-6 relative for these smooth pieces)
        base = mesh_stiffness(spur, model, n_points=max(SECTION_POINTS, grid.size), **opts)
    shifted = grid[:, None] + offsets[None, :]
    k = base.evaluate(shifted.ravel()).reshape(shifted.shape).mean(axis=1)
    info["spur_section_k_mean_N_per_m"] = float(base.mean)
    return MeshStiffness(pair=spur, model=model, theta=grid, k=k, period=period, breaks=(), info=info)
