"""Explicit fixed-step discretisation of a CasADi right-hand side (prediction models, observers)."""

from __future__ import annotations

from typing import Any

__all__ = ["rk4_substeps"]


def rk4_substeps(f: Any, x: Any, h: Any, m: int, *args: Any) -> Any:
    """The state after ``m`` classical RK4 steps of size ``h`` of ``dx/dt = f(x, *args)``.

    ``f`` is a CasADi Function (or any callable on CasADi expressions) of the state first and
    then ``args``, held constant over the steps (a zero-order-held input, a load); ``x`` is a
    symbolic state. Returns the symbolic expression of x(m h). Used by the MPC and NMPC
    prediction models and the drive's observer model.
    """
    xk = x
    for _ in range(m):
        k1 = f(xk, *args)
        k2 = f(xk + h / 2 * k1, *args)
        k3 = f(xk + h / 2 * k2, *args)
        k4 = f(xk + h * k3, *args)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xk
