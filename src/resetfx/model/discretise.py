"""Discretisation of the controller at the loop rate, and the float64 discrete reference controller.

Owns: continuous block -> discrete state space (Tustin, prewarped Tustin, ZOH, matched pole-zero),
the choice of a fixed-point-friendly realisation (real modal form when the poles are real and
distinct), and :class:`FloatController`, the float64 discrete-time controller that runs any sequence
and is the reference for everything fixed-point.

:class:`FloatController` resets by the discrete reset law of :mod:`resetfx.model.reset_law` (the one
float64 definition, also compiled into the emulator's float kernel).  A_rho = gamma I commutes with
any change of state coordinates, so the realisation chosen here does not change the reset law.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.model import exact
from resetfx.model.canonical import ss2tf
from resetfx.model.controller import Controller
from resetfx.model.reset_law import reset_fires, trigger_sign
from resetfx.model.statespace import StateSpace, siso_arrays, siso_tuples, transfer_at

METHODS = ("tustin", "zoh", "matched")
_METHOD_ALIASES = {"tustin": "tustin", "bilinear": "tustin", "trapezoid": "tustin", "zoh": "zoh",
                   "zero_order_hold": "zoh", "matched": "matched", "mpz": "matched", "matched_pole_zero": "matched"}


def parse_method(value, field: str = "discretisation.method") -> str:
    if isinstance(value, str) and value.strip().lower() in _METHOD_ALIASES:
        return _METHOD_ALIASES[value.strip().lower()]
    raise SpecError(field, f"unknown discretisation method {value!r}", "tustin, zoh, matched")


@dataclass(frozen=True)
class DiscreteSS:
    """SISO discrete state space x[k+1] = Ad x[k] + Bd u[k], y[k] = Cd x[k] + Dd u[k]."""

    Ad: tuple[tuple[float, ...], ...]
    Bd: tuple[float, ...]
    Cd: tuple[float, ...]
    Dd: float
    dt: float

    @property
    def order(self) -> int:
        return len(self.Bd)

    def matrices(self):
        """Ad (n, n), Bd (n, 1), Cd (1, n), Dd (1, 1) as float64 arrays."""
        return siso_arrays(self.Ad, self.Bd, self.Cd, self.Dd)

    @staticmethod
    def from_matrices(A, B, C, D, dt) -> "DiscreteSS":
        return DiscreteSS(*siso_tuples(A, B, C, D), float(dt))

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """G(e^{j omega dt}) for an array of angular frequencies in rad/s."""
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        if self.order == 0:
            return np.full(w.shape, self.Dd, dtype=complex)
        return transfer_at(self.matrices(), np.exp(1j * w * self.dt))

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.matrices()[0]) if self.order else np.array([], dtype=complex)

    def zeros(self) -> np.ndarray:
        if self.order == 0:
            return np.array([], dtype=complex)
        num, den = ss2tf(*self.matrices())
        return np.roots(np.trim_zeros(np.asarray(num[0]), "f")) if np.any(num[0]) else np.array([], dtype=complex)


@dataclass(frozen=True)
class DiscreteBlock:
    name: str
    role: str
    ss: DiscreteSS
    is_reset: bool = False
    gamma: float = 1.0
    shaping: DiscreteSS | None = None


@dataclass(frozen=True)
class DiscreteController:
    name: str
    blocks: tuple[DiscreteBlock, ...]
    fs_hz: float
    method: str
    prewarp_hz: float | None = None

    @property
    def dt(self) -> float:
        return 1.0 / self.fs_hz


def _modal(ss: DiscreteSS) -> DiscreteSS:
    """Real modal realisation when the poles are distinct (best for fixed point): each real pole is
    a first-order recursion ``x_i <- lambda_i x_i + b_i u`` and each complex pair a 2x2 rotation block
    ``[[sigma, omega], [-omega, sigma]]`` (:func:`resetfx.model.exact.modal_blocks`), whose range the
    proof of :mod:`resetfx.fixedpoint.range_proof` bounds with or without resets.  Repeated poles
    keep the given realisation.  Computed on the exact path: the same coefficients on every CPU."""
    n = ss.order
    if n <= 1:
        return ss
    m = exact.modal_blocks(ss.Ad, ss.Bd, ss.Cd)
    if m is None:
        return ss
    ad, bm, cm, _sizes = m
    return DiscreteSS(ad, bm, cm, float(ss.Dd), ss.dt)


def discretise_ss(ss: StateSpace, fs_hz: float, method: str = "tustin", prewarp_hz: float | None = None,
                  field: str = "block") -> DiscreteSS:
    """Discretise one continuous SISO block at ``fs_hz``.

    * ``tustin``: s = 2/T (z-1)/(z+1); with ``prewarp_hz`` = f0, T is replaced by 2 tan(w0 T/2)/w0
      so the response is exact at f0.
    * ``zoh``: exact for piecewise-constant inputs.
    * ``matched``: poles and finite zeros mapped by z = exp(sT), zeros at infinity mapped to z = -1,
      gain matched at DC (at w = 2 pi fs/100 when the DC gain is 0 or infinite).
    """
    method = parse_method(method)
    dt = 1.0 / fs_hz
    if ss.order == 0:
        return DiscreteSS((), (), (), ss.D, dt)
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    # every formula below runs on the exact path (resetfx.model.exact): numpy/scipy's LAPACK would give
    # last-bit differences between CPUs, and these numbers become the firmware's coefficients
    if method == "tustin":
        dt_eff = dt
        if prewarp_hz is not None:
            w0 = 2 * math.pi * prewarp_hz
            if not (0 < w0 * dt / 2 < math.pi / 2):
                raise SpecError("discretisation.prewarp_hz", f"{prewarp_hz} Hz is not below fs/2", f"0 < f < {fs_hz / 2}")
            dt_eff = 2 * math.tan(w0 * dt / 2) / w0
        Ad, Bd, Cd, Dd = exact.bilinear(A, B, C, D, dt_eff)
    elif method == "zoh":
        Ad, Bd, Cd, Dd = exact.zoh(A, B, C, D, dt)
    else:
        Ad, Bd, Cd, Dd = exact.matched(A, B, C, D, dt)
    flat = [v for row in Ad for v in row] + list(Bd) + list(Cd) + [Dd]
    if not all(math.isfinite(v) for v in flat):
        raise SpecError(field, f"{method} discretisation gave non-finite coefficients", "a block with moderate coefficients")
    return _modal(DiscreteSS(tuple(tuple(r) for r in Ad), tuple(Bd), tuple(Cd), float(Dd), dt))


def discretise(controller: Controller, fs_hz: float = 20_000.0, method: str = "tustin",
               prewarp_hz: float | None = None) -> DiscreteController:
    """Discretise every block (and every shaping filter) of ``controller`` with the same method.

    Parameters
    ----------
    controller : Controller
        The continuous-time controller.
    fs_hz : float
        Sample rate, Hz.
    method : str
        ``"tustin"``, ``"zoh"`` or ``"matched"`` (exact path, :mod:`resetfx.model.exact`).
    prewarp_hz : float, optional
        Tustin prewarping frequency, Hz.

    Returns
    -------
    DiscreteController
        One discrete state space per block, in the controller's order."""
    if not (isinstance(fs_hz, (int, float)) and math.isfinite(fs_hz) and fs_hz > 0):
        raise SpecError("loop.rate_hz", f"sampling rate must be positive, got {fs_hz!r}", "> 0 Hz")
    method = parse_method(method)
    fastest = _fastest_corner_hz(controller)
    if fastest > fs_hz / 2:
        raise SpecError("loop.rate_hz", f"sampling rate {fs_hz:g} Hz is below twice the highest corner "
                        f"frequency {fastest:g} Hz", f">= {2 * fastest:g} Hz")
    blocks = []
    for b in controller.blocks:
        d = discretise_ss(b.ss, fs_hz, method, prewarp_hz, b.name)
        if b.is_reset:
            shp = discretise_ss(b.shaping.ss, fs_hz, method, prewarp_hz, b.shaping.name) if b.shaping else None
            blocks.append(DiscreteBlock(b.name, b.role, d, True, b.gamma, shp))
        else:
            blocks.append(DiscreteBlock(b.name, b.role, d))
    return DiscreteController(controller.name, tuple(blocks), float(fs_hz), method, prewarp_hz)


def _fastest_corner_hz(controller: Controller) -> float:
    fastest = 0.0
    for b in controller.blocks:
        systems = [b.ss] + ([b.shaping.ss] if getattr(b, "shaping", None) is not None else [])
        for ss in systems:
            num, den = ss.tf()
            roots = list(np.roots(den)) if len(den) > 1 else []
            num = np.trim_zeros(np.asarray(num, dtype=float), "f")
            if num.size > 1:
                roots += list(np.roots(num))
            for r in roots:
                fastest = max(fastest, abs(r) / (2 * math.pi))
    return fastest


class FloatController:
    """float64 discrete controller: the reference for the fixed-point IR.

    ``step(e)`` consumes one input sample and returns the controller output; ``run(e_array)`` a whole
    signal, with the reset events of every block.  ``zero_test`` and
    ``zeno_guard`` select the reset law (:func:`resetfx.model.reset_law.reset_fires`); a reference
    for an IR must use the IR's (:func:`resetfx.flow.compare.reset_law`), the defaults are those of
    the default policy.
    """

    def __init__(self, dc: DiscreteController, zero_test: bool = True, zeno_guard: bool = True):
        for name, v in (("zero_test", zero_test), ("zeno_guard", zeno_guard)):
            if not isinstance(v, (bool, np.bool_)):
                raise SpecError(f"controller.{name}", f"{v!r} is not a boolean", "true or false")
        self.dc = dc
        self.zero_test = bool(zero_test)
        self.zeno_guard = bool(zeno_guard)
        self._mats = [b.ss.matrices() for b in dc.blocks]
        self._shp = [b.shaping.matrices() if b.shaping is not None else None for b in dc.blocks]
        self.reset()

    def reset(self):
        self.x = [np.zeros(m[0].shape[0]) for m in self._mats]
        self.xs = [np.zeros(s[0].shape[0]) if s is not None else None for s in self._shp]
        self.prev_sign = [0] * len(self._mats)
        self.prev_reset = [False] * len(self._mats)

    def step(self, e: float) -> tuple[float, list[bool]]:
        u = float(e)
        resets = []
        for i, b in enumerate(self.dc.blocks):
            A, B, C, D = self._mats[i]
            fired = False
            if b.is_reset:
                trig = u
                if self._shp[i] is not None:
                    As, Bs, Cs, Ds = self._shp[i]
                    xs = self.xs[i]
                    trig = float(Cs[0] @ xs + Ds[0, 0] * u) if xs.size else float(Ds[0, 0] * u)
                    self.xs[i] = As @ xs + Bs[:, 0] * u if xs.size else xs
                sgn = trigger_sign(trig)
                fired = reset_fires(sgn, self.prev_sign[i], self.prev_reset[i], self.zero_test, self.zeno_guard)
                self.prev_sign[i] = sgn
                self.prev_reset[i] = fired
                if fired:
                    self.x[i] = b.gamma * self.x[i]
            x = self.x[i]
            y = float(C[0] @ x + D[0, 0] * u) if x.size else float(D[0, 0] * u)
            if x.size:
                self.x[i] = A @ x + B[:, 0] * u
            u = y
            resets.append(fired)
        return u, resets

    def run(self, e) -> tuple[np.ndarray, np.ndarray]:
        """Outputs and a (n_samples, n_blocks) bool array of reset events."""
        e = np.asarray(e, dtype=float)
        out = np.empty(e.shape[0])
        rs = np.zeros((e.shape[0], len(self.dc.blocks)), dtype=bool)
        for k, ek in enumerate(e):
            out[k], r = self.step(ek)
            rs[k] = r
        return out, rs
