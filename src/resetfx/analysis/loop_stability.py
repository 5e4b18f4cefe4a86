"""Whether the linearised closed loop of a reset controller on an open-loop unstable plant is stable.

Owns :func:`df_loop_unstable_poles` and :func:`check_closed_loop`, the check the spec and the
pipeline run for a plant with a pole of ``Re > 0`` (``docs/plants.md``):

* a *linear* controller (no reset element): the eigenvalues of the closed loop of the discretised
  controller with the exact sampled plant (:func:`resetfx.model.loop_check.linear_closed_loop_poles`)
  must lie inside the unit circle -- exact for that linear loop;
* a controller with reset elements: the Nyquist criterion on the DF loop.  The open loop is the
  discretised controller with each reset element's base linear system multiplied by its DF correction
  ``N_DF(j w) / R_bls(j w)`` (the continuous describing function over the continuous base linear
  system, :func:`resetfx.analysis.hosidf.describing_function`), times the exact sampled plant
  (:meth:`resetfx.model.plant.SplitZoh.discrete_ss`, DAC update and input delay included).  The
  contour is the circle ``|z| = rho``, ``rho = 1 + eps`` just outside the unit circle (poles at
  ``z = 1`` of integrators lie inside it, no indentation needed); the loop is stable when the winding
  number of ``1 + L`` about 0 equals the number of open-loop poles outside the contour (the sampled
  plant's unstable poles).  This is the DF (first-harmonic) approximation used to design reset
  controllers, not a proof of stability of the reset loop (no H_beta condition is evaluated).

The base linear system of a CgLp is often itself unstable in closed loop (the reset element's phase
lead exists only in the DF), which is why reset controllers are judged on the DF loop.
"""
from __future__ import annotations

import math

import numpy as np

from resetfx.analysis.hosidf import describing_function
from resetfx.core.errors import SpecError
from resetfx.model.controller import Controller
from resetfx.model.discretise import DiscreteController
from resetfx.model.loop_check import STABILITY_MARGIN, linear_closed_loop_poles
from resetfx.model.plant import PlantSpec, SplitZoh
from resetfx.model.plant_forms import unstable_pole_count

#: Grid of the Nyquist contour: angles per half circle (log-spaced towards z = rho).
NYQUIST_POINTS = 8_000
#: Frequencies (rad/s, log-spaced from DF_LOW_RAD_S to pi/T) where the DF corrections are evaluated;
#: interpolated in log-frequency in between, held below (the correction tends to a constant).
DF_POINTS = 400
DF_LOW_RAD_S = 1e-2


def _df_correction(reset, w: np.ndarray, T: float) -> np.ndarray:
    """``N_DF(j w) / R_bls(j w)`` of a reset element on ``w`` (interpolated from DF_POINTS values)."""
    grid = np.logspace(math.log10(DF_LOW_RAD_S), math.log10(math.pi / T), DF_POINTS)
    corr = np.asarray(describing_function(reset, grid)) / reset.freq_response(grid)
    lw = np.log(np.clip(w, grid[0], grid[-1]))
    lg = np.log(grid)
    return np.interp(lw, lg, corr.real) + 1j * np.interp(lw, lg, corr.imag)


def _transfer(matrices, z: np.ndarray) -> np.ndarray:
    """C (zI - A)^-1 B + D at every point of ``z`` in one batched solve."""
    A, B, C, D = matrices
    n = A.shape[0]
    if n == 0:
        return np.full(z.shape, D[0, 0], dtype=complex)
    M = z[:, None, None] * np.eye(n)[None, :, :] - A[None, :, :]
    x = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (z.size, n, 1)))
    return (C[None, :, :] @ x)[:, 0, 0] + D[0, 0]


def _contour(T: float, unstable_z: np.ndarray) -> tuple[float, np.ndarray]:
    """(rho, theta): the radius just outside the unit circle and the angles 0 .. pi."""
    gap = float(np.min(np.abs(unstable_z)) - 1.0) if unstable_z.size else 1.0
    eps = min(1e-5, 0.1 * gap)
    theta = np.concatenate([[0.0], np.logspace(math.log10(eps * 1e-3), math.log10(math.pi), NYQUIST_POINTS)])
    return 1.0 + eps, theta


def df_loop_unstable_poles(controller: Controller, dc: DiscreteController, zoh: SplitZoh, in_per_code: float,
                           out_to_counts: float) -> int:
    """Closed-loop poles outside the unit circle of the DF loop (Nyquist, module docstring).

    Parameters
    ----------
    controller : Controller
        The continuous controller in counts -> codes (its reset elements' DFs).
    dc : DiscreteController
        The same controller discretised.
    zoh : SplitZoh
        The sampled plant.
    in_per_code, out_to_counts : float
        Plant-input units per DAC code, encoder counts per plant-output unit.

    Returns
    -------
    int
        ``P_out - W``: 0 when the DF loop is stable.
    """
    T = zoh.period_s
    Ap, Bp, Cp, Dp = zoh.discrete_ss()
    zpoles = np.linalg.eigvals(Ap)
    p_out_plant = zpoles[np.abs(zpoles) > 1.0 + 1e-12]
    rho, theta = _contour(T, p_out_plant)
    z = rho * np.exp(1j * theta)
    L = _transfer((Ap, Bp * in_per_code, Cp * out_to_counts, Dp), z)
    cont = {b.name: b for b in controller.blocks}
    p_out = int(p_out_plant.size)
    for blk in dc.blocks:
        if blk.ss.order == 0:
            L = L * blk.ss.Dd
            continue
        L = L * _transfer(blk.ss.matrices(), z)
        cp = blk.ss.poles()
        p_out += int(np.sum(np.abs(cp) > rho))
        if blk.is_reset:
            L = L * _df_correction(cont[blk.name], theta / T, T)
    f = 1.0 + L
    if not np.all(np.isfinite(f)) or np.any(f == 0):
        return max(p_out, 1)
    dphi = np.diff(np.unwrap(np.angle(f)))
    winding = int(round(2.0 * float(np.sum(dphi)) / (2.0 * math.pi)))
    return p_out - winding


def check_closed_loop(controller: Controller, dc: DiscreteController, plant: PlantSpec, period_s: float,
                      split_s: float, in_per_code: float, out_to_counts: float, when: str) -> None:
    """Refuse an open-loop unstable plant whose linearised closed loop is unstable (module docstring).

    Parameters
    ----------
    controller : Controller
        The continuous controller in counts -> codes.
    dc : DiscreteController
        The same controller discretised.
    plant : PlantSpec
        The plant (with its input delay).
    period_s, split_s : float
        The loop period and the DAC update instant.
    in_per_code, out_to_counts : float
        Plant-input units per DAC code, encoder counts per plant-output unit.
    when : str
        Where the DAC update was taken from, for the message.

    Raises
    ------
    SpecError
        ``plant``: the linear (base-linear for a linear controller, DF for a reset controller)
        closed loop is unstable.
    """
    zoh = SplitZoh.from_plant(plant, period_s, split_s)
    n_rhp = unstable_pole_count(plant.tf()[1])
    if not any(b.is_reset for b in dc.blocks):
        rho = float(np.max(np.abs(linear_closed_loop_poles(dc, zoh, in_per_code, out_to_counts)), initial=0.0))
        if not (math.isfinite(rho) and rho <= STABILITY_MARGIN):
            raise SpecError("plant", f"the plant is open-loop unstable ({n_rhp} pole(s) with Re > 0) and the linear "
                            f"closed loop with this controller is unstable too (largest closed-loop |z| = {rho:.6g}; "
                            f"discretised controller, exact sampled plant, {when})",
                            "a controller that stabilises the loop (docs/plants.md)")
        return
    bad = df_loop_unstable_poles(controller, dc, zoh, in_per_code, out_to_counts)
    if bad != 0:
        raise SpecError("plant", f"the plant is open-loop unstable ({n_rhp} pole(s) with Re > 0) and the DF closed "
                        f"loop with this controller is unstable too (Nyquist: {bad} closed-loop pole(s) outside the "
                        f"unit circle; discretised controller with each reset element's DF, exact sampled plant, "
                        f"{when})", "a controller that stabilises the loop (docs/plants.md)")
