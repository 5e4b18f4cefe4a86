"""The closed-loop poles of a linear discrete controller with the exact sampled plant.

Owns :func:`linear_closed_loop_poles`, the exact linear part of the check an open-loop unstable plant
gets (:mod:`resetfx.analysis.loop_stability` runs it for a linear controller and the DF Nyquist
criterion for a reset controller).  The loop, exactly:

* the controller is the *discretised* controller in counts -> DAC codes (every block in series, each
  reset element replaced by its base linear system: no reset ever fires, the same loop as
  :func:`resetfx.emulation.loop_gain.discrete_loop_gain`), in float64, without quantisation;
* the plant is the *exact sampled plant* the emulator steps (:meth:`resetfx.model.plant.SplitZoh.discrete_ss`):
  ZOH over the loop period with the DAC update ``split_s`` into the period and the plant's input
  delay (``q`` whole periods and the remainder ``r``), the encoder read at the period start;
* the loop is closed with unit negative feedback in counts (``e = r - y``, no encoder quantisation,
  no DAC saturation); it is stable when every eigenvalue of the closed-loop state matrix lies
  strictly inside the unit circle, with a margin: spectral radius ``<= STABILITY_MARGIN``.

It says nothing about the loop once the DAC saturates (an unstable plant with a saturated actuator has
a bounded region of attraction).  The eigenvalues come from LAPACK; they decide accept/refuse only and
never reach a coefficient.
"""
from __future__ import annotations

import numpy as np

from resetfx.model.discretise import DiscreteController
from resetfx.model.plant import SplitZoh

#: Spectral radius above which the linear closed loop counts as unstable.
STABILITY_MARGIN = 1.0 - 1e-9


def _controller_ss(dc: DiscreteController):
    """All blocks in series (resets ignored): (A, B, C, D) in counts -> codes."""
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for blk in dc.blocks:
        if blk.ss.order == 0:
            a2, b2, c2 = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
            d2 = np.array([[blk.ss.Dd]])
        else:
            a2, b2, c2, d2 = blk.ss.matrices()
        n1, n2 = A.shape[0], a2.shape[0]
        An = np.zeros((n1 + n2, n1 + n2))
        An[:n1, :n1] = A
        An[n1:, :n1] = b2 @ C
        An[n1:, n1:] = a2
        Bn = np.vstack([B, b2 @ D])
        Cn = np.hstack([d2 @ C, c2])
        A, B, C, D = An, Bn, Cn, d2 @ D
    return A, B, C, D


def linear_closed_loop_poles(dc: DiscreteController, zoh: SplitZoh, in_per_code: float,
                             out_to_counts: float) -> np.ndarray:
    """Eigenvalues of the linear closed loop (module docstring).

    Parameters
    ----------
    dc : DiscreteController
        The discrete controller in counts -> DAC codes.
    zoh : SplitZoh
        The sampled plant (with its split and input delay).
    in_per_code : float
        Plant-input units per DAC code.
    out_to_counts : float
        Encoder counts per plant-output unit.

    Returns
    -------
    numpy.ndarray
        Complex closed-loop poles (z-plane).
    """
    Ac, Bc, Cc, Dc = _controller_ss(dc)
    Ap, Bp, Cp, _ = zoh.discrete_ss()
    Bp = Bp * in_per_code
    Cp = Cp * out_to_counts
    n_p, n_c = Ap.shape[0], Ac.shape[0]
    # u = Cc xc + Dc e, e = -Cp w (Dp = 0: no algebraic loop)
    M = np.zeros((n_p + n_c, n_p + n_c))
    M[:n_p, :n_p] = Ap - Bp @ Dc @ Cp
    M[:n_p, n_p:] = Bp @ Cc
    M[n_p:, :n_p] = -Bc @ Cp
    M[n_p:, n_p:] = Ac
    return np.linalg.eigvals(M)
