"""Time-varying mesh stiffness of spur gear pairs (thesis chapter 4.3 and section 7.1).

Models (``mesh_stiffness(pair, model=...)``):

``"energy"``
    The thesis' potential-energy method: Hertz + bending + shear + axial compression of each
    tooth as a cantilever on its base circle (Eqs. 4.5-4.33).
``"energy-foundation"``
    The same plus the fillet-foundation compliance of Sainsot, Velex & Duverger (2004) and the
    tooth part between root and base circle (Chen & Shao 2011).
``"iso6336"``
    ISO 6336-1 Method B single-tooth stiffness c' and mesh stiffness c_gamma_alpha, as a square
    wave with single-contact value c' b and double-contact value 1.75 c' b (mean c_gamma_alpha b).
``"fe"``
    Plane finite elements (:mod:`gearctl.stiffness.fe`); for the built-in designs at the default
    settings from the FE data shipped with gearctl (:mod:`gearctl.stiffness.fe_data`).

A :class:`~gearctl.geometry.HelicalPair` is computed by the slicing method
(:mod:`gearctl.stiffness.helical`) with any of these models per transverse slice.
"""

from __future__ import annotations

from typing import Any

from gearctl._validate import check_in
from gearctl.registry import STIFFNESS_MODELS
from gearctl.stiffness.fourier import FourierSeries
from gearctl.stiffness.result import MeshStiffness

__all__ = ["BUILTIN_MODELS", "MODELS", "FitDomainWarning", "FourierSeries", "IsoRangeWarning",
           "MeshStiffness", "ModelComparison", "compare_models", "iso6336_stiffness",
           "mesh_stiffness"]

#: Names accepted by :func:`mesh_stiffness`: a live view of
#: :data:`gearctl.registry.STIFFNESS_MODELS` (the registry is the single source).
MODELS = STIFFNESS_MODELS.live_names()
#: The models this module dispatches itself; any other registered model is built by its own
#: registry factory ``(pair, n_points=None, **opts) -> MeshStiffness``.
BUILTIN_MODELS = ("energy", "energy-foundation", "iso6336", "fe")


def mesh_stiffness(pair: Any, model: str = "energy", n_points: int | None = None,
                   **opts: Any) -> MeshStiffness:
    """Mesh stiffness k(theta) of ``pair`` over one mesh period.

    Parameters
    ----------
    pair : GearPair or HelicalPair
        The gear pair (transverse contact ratio in (1, 2)); a helical pair is sliced.
    model : str
        Stiffness model: one of :data:`MODELS` -- the built-in "energy", "energy-foundation",
        "iso6336", "fe" (see the module docstring) or any model registered in
        :data:`gearctl.registry.STIFFNESS_MODELS` (built by its registry factory).
    n_points : int, optional
        Uniform pinion angles over the period (default 1,000; the FE model uses its own
        ``positions`` option instead).
    **opts
        Model options: ``plane``, ``n_quad``, ``theta`` (energy models; foundation also
        ``u_f``, ``include_foundation``, ``include_root_section``); ``load_per_width``,
        ``c_r`` (iso6336); ``positions``, ``refine``, ``plane``, ``torque``, ``quiet`` (fe).

    Returns
    -------
    MeshStiffness
    """
    check_in("model", model, MODELS)
    from gearctl.geometry import HelicalPair

    if model not in BUILTIN_MODELS and not isinstance(pair, HelicalPair):
        kwargs = dict(opts) if n_points is None else {**opts, "n_points": n_points}
        return STIFFNESS_MODELS.build(model, pair, **kwargs)

    if isinstance(pair, HelicalPair):
        from gearctl.stiffness.helical import helical_mesh_stiffness

        return helical_mesh_stiffness(pair, model, n_points, **opts)
    if model == "fe":
        from gearctl.stiffness import fe

        return fe.fe_mesh_stiffness(pair, **opts)
    kwargs = dict(opts)
    if n_points is not None:
        kwargs["n_points"] = n_points
    if model == "energy":
        from gearctl.stiffness.energy import energy_mesh_stiffness

        return energy_mesh_stiffness(pair, **kwargs)
    if model == "energy-foundation":
        from gearctl.stiffness.foundation import foundation_mesh_stiffness

        return foundation_mesh_stiffness(pair, **kwargs)
    from gearctl.stiffness.iso6336 import iso_mesh_stiffness

    return iso_mesh_stiffness(pair, **kwargs)


def compare_models(*args: Any, **kwargs: Any) -> Any:
    """Compare models over pairs; see :func:`gearctl.stiffness.compare.compare_models`."""
    from gearctl.stiffness.compare import compare_models as _compare

    return _compare(*args, **kwargs)


_LAZY = {
    "ModelComparison": "gearctl.stiffness.compare",
    "FitDomainWarning": "gearctl.stiffness.foundation",
    "IsoRangeWarning": "gearctl.stiffness.iso6336",
    "iso6336_stiffness": "gearctl.stiffness.iso6336",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gearctl.stiffness' has no attribute {name!r}")
