"""Continuous-time controller model: blocks, reset elements, sequences, the paper's PI+CgLp and plant.

This module owns *what the controller is* in continuous time.  Every block is a SISO state-space
system (A, B, C, D) with a transfer-function view; a reset element adds the reset matrix
A_rho = gamma * I (paper eq. ``E2``) and, optionally, a shaping filter whose output decides the reset
instants (paper Fig. ``extra_control_structure``).  A :class:`Controller` is an ordered series of
blocks; the four orderings of the paper's TABLE ``T1`` are available by number and by name.

Frequencies given by users are in Hz (as in the paper's tables); everything inside the models is
rad/s (``omega_rad_s``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable, Mapping, Sequence, Union

import numpy as np
from scipy import signal

from resetfx.core.errors import SpecError, check_positive as _check_positive

TWO_PI = 2.0 * math.pi


def hz_to_rad_s(freq_hz: float) -> float:
    return TWO_PI * float(freq_hz)


def _check_gamma(field_name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be a number, got {value!r}", "-1 <= gamma <= 1") from None
    if not math.isfinite(v) or v < -1.0 or v > 1.0:
        raise SpecError(field_name, f"gamma = {value!r} is outside the reset-matrix range", "-1 <= gamma <= 1")
    return v


@dataclass(frozen=True)
class StateSpace:
    """SISO continuous-time state space, stored as tuples so it is hashable and frozen."""

    A: tuple[tuple[float, ...], ...]
    B: tuple[float, ...]
    C: tuple[float, ...]
    D: float

    @property
    def order(self) -> int:
        return len(self.B)

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = self.order
        A = np.array(self.A, dtype=float).reshape(n, n)
        B = np.array(self.B, dtype=float).reshape(n, 1)
        C = np.array(self.C, dtype=float).reshape(1, n)
        D = np.array([[self.D]], dtype=float)
        return A, B, C, D

    @staticmethod
    def from_matrices(A, B, C, D) -> "StateSpace":
        A = np.atleast_2d(np.asarray(A, dtype=float))
        n = A.shape[0] if A.size else 0
        B = np.asarray(B, dtype=float).reshape(n)
        C = np.asarray(C, dtype=float).reshape(n)
        D = float(np.asarray(D, dtype=float).reshape(-1)[0]) if np.size(D) else 0.0
        return StateSpace(tuple(tuple(float(x) for x in row) for row in A.reshape(n, n)),
                          tuple(float(x) for x in B), tuple(float(x) for x in C), D)

    @staticmethod
    def from_tf(num: Sequence[float], den: Sequence[float], field_name: str = "block") -> "StateSpace":
        num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
        if den.size == 0:
            raise SpecError(field_name, "denominator is zero", "a non-zero polynomial")
        if num.size == 0:
            num = np.array([0.0])
        if num.size > den.size:
            raise SpecError(field_name, f"improper transfer function (numerator degree {num.size - 1} > "
                            f"denominator degree {den.size - 1})", "proper blocks: deg(num) <= deg(den)")
        if den.size == 1:
            d = float(num[-1] / den[0])
            if not math.isfinite(d):
                raise SpecError(field_name, "the gain num/den is not finite", "finite coefficients")
            return StateSpace((), (), (), d)
        with np.errstate(all="ignore"):
            A, B, C, D = signal.tf2ss(num, den)
        ss = StateSpace.from_matrices(A, B, C, D) if all(np.all(np.isfinite(m)) for m in (A, B, C, D)) else None
        if ss is None or not ss._round_trips():
            # e.g. den = [1e-308, 1]: normalising by 1e-308 gives a realisation whose poles, or the
            # transfer function recomputed from it, overflow (ss2tf raises LinAlgError on NaN)
            raise SpecError(field_name, "the coefficients span too wide a range: their realisation overflows "
                            "(normalising by the leading denominator coefficient)", "finite coefficients of moderate range")
        return ss

    def _round_trips(self) -> bool:
        """True when the poles and the transfer function of this realisation are finite."""
        try:
            with np.errstate(all="ignore"):
                num, den = self.tf()
                poles = self.poles()
        except (np.linalg.LinAlgError, ValueError, OverflowError):
            return False
        return bool(np.all(np.isfinite(num)) and np.all(np.isfinite(den)) and np.all(np.isfinite(poles)))

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        if self.order == 0:
            return np.array([self.D]), np.array([1.0])
        num, den = signal.ss2tf(*self.matrices())
        num = np.asarray(num[0], dtype=float)
        # ss2tf leaves round-off (~1e-16 relative) where leading numerator coefficients are exactly
        # zero (e.g. a constant numerator over a 2nd-order denominator); their roots would be
        # spurious zeros near 1e19 rad/s (rate check refuses the block, matched z = exp(s T) overflows)
        num = np.where(np.abs(num) <= 1e-12 * np.max(np.abs(num), initial=0.0), 0.0, num)
        return num, np.asarray(den)

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """G(j omega) for an array of angular frequencies."""
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        if self.order == 0:
            return np.full(w.shape, self.D, dtype=complex)
        A, B, C, D = self.matrices()
        n = self.order
        out = np.empty(w.shape, dtype=complex)
        eye = np.eye(n)
        for i, wi in enumerate(w):
            out[i] = (C @ np.linalg.solve(1j * wi * eye - A, B))[0, 0] + D[0, 0]
        return out

    def eval_s(self, s: complex) -> complex:
        if self.order == 0:
            return complex(self.D)
        A, B, C, D = self.matrices()
        return complex((C @ np.linalg.solve(s * np.eye(self.order) - A, B))[0, 0] + D[0, 0])

    def poles(self) -> np.ndarray:
        if self.order == 0:
            return np.array([], dtype=complex)
        return np.linalg.eigvals(self.matrices()[0])

    def series(self, other: "StateSpace") -> "StateSpace":
        """self followed by other (other(self(u)))."""
        if self.order == 0 and other.order == 0:
            return StateSpace((), (), (), self.D * other.D)
        A1, B1, C1, D1 = self.matrices()
        A2, B2, C2, D2 = other.matrices()
        n1, n2 = self.order, other.order
        A = np.zeros((n1 + n2, n1 + n2))
        A[:n1, :n1] = A1
        A[n1:, n1:] = A2
        A[n1:, :n1] = B2 @ C1
        B = np.vstack([B1, B2 @ D1])
        C = np.hstack([D2 @ C1, C2])
        D = D2 @ D1
        return StateSpace.from_matrices(A, B, C, D)


@dataclass(frozen=True)
class LinearBlock:
    """A linear controller part.  ``role`` is one of lead, lag, lowpass, shaping, gain, custom."""

    name: str
    role: str
    ss: StateSpace
    params: tuple[tuple[str, float], ...] = ()
    is_reset: bool = field(default=False, init=False)

    def freq_response(self, omega_rad_s) -> np.ndarray:
        return self.ss.freq_response(omega_rad_s)

    def param(self, key: str) -> float:
        return dict(self.params)[key]


@dataclass(frozen=True)
class ResetElement:
    """General SISO reset element (paper eq. ``general reset controller``) with A_rho = gamma*I.

    ``shaping`` is the optional shaping filter C_s whose output R_s(t) decides the reset instants
    (its input is the reset element's input).
    """

    name: str
    role: str
    ss: StateSpace
    gamma: float
    shaping: LinearBlock | None = None
    params: tuple[tuple[str, float], ...] = ()
    is_reset: bool = field(default=True, init=False)

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """Base linear system's response (not the DF; see ``resetfx.analysis.hosidf``)."""
        return self.ss.freq_response(omega_rad_s)

    def with_shaping(self, shaping: LinearBlock | None) -> "ResetElement":
        return replace(self, shaping=shaping)


Block = Union[LinearBlock, ResetElement]


# ---------------------------------------------------------------------------------------------
# Block factories (frequencies in Hz, as the paper states them)
# ---------------------------------------------------------------------------------------------

def gain(k: float, name: str = "gain") -> LinearBlock:
    k = float(k)
    if not math.isfinite(k):
        raise SpecError(f"{name}.k", f"must be finite, got {k!r}", "a finite number")
    return LinearBlock(name, "gain", StateSpace((), (), (), k), (("k", k),))


def pi(kp: float, wi_hz: float, name: str = "lag") -> LinearBlock:
    """PI = Kp (1 + wi/s) (the lag part of PI+CgLp)."""
    kp = float(kp)
    if not math.isfinite(kp) or kp == 0.0:
        raise SpecError(f"{name}.kp", f"must be finite and non-zero, got {kp!r}", "a non-zero number")
    wi = hz_to_rad_s(_check_positive(f"{name}.wi_hz", wi_hz))
    # Realised as a pure integrator of the input plus feedthrough: x' = u, y = Kp*wi*x + Kp*u.
    ss = StateSpace(((0.0,),), (1.0,), (kp * wi,), kp)
    return LinearBlock(name, "lag", ss, (("kp", kp), ("wi_hz", float(wi_hz))))


def lag(wi_hz: float, name: str = "lag") -> LinearBlock:
    """Pure lag (1 + wi/s), the paper's simple example."""
    return replace(pi(1.0, wi_hz, name), params=(("kp", 1.0), ("wi_hz", float(wi_hz))))


def lead(wd_hz: float, wt_hz: float | None, name: str = "lead") -> LinearBlock:
    """Lead (1 + s/wd)/(1 + s/wt); with wt None the improper pure lead 1 + s/wd (analysis only)."""
    wd = hz_to_rad_s(_check_positive(f"{name}.wd_hz", wd_hz))
    if wt_hz is None:
        raise SpecError(f"{name}.wt_hz", "an untamed lead (1 + s/wd) is improper and cannot be realised",
                        "a taming frequency wt_hz > wd_hz")
    wt = hz_to_rad_s(_check_positive(f"{name}.wt_hz", wt_hz))
    ss = StateSpace.from_tf([1.0 / wd, 1.0], [1.0 / wt, 1.0], name)
    return LinearBlock(name, "lead", ss, (("wd_hz", float(wd_hz)), ("wt_hz", float(wt_hz))))


def lowpass(wf_hz: float, name: str = "lowpass") -> LinearBlock:
    wf = hz_to_rad_s(_check_positive(f"{name}.wf_hz", wf_hz))
    ss = StateSpace(((-wf,),), (1.0,), (wf,), 0.0)
    return LinearBlock(name, "lowpass", ss, (("wf_hz", float(wf_hz)),))


def shaping_filter(wc_hz: float, wf_hz: float, a: float, name: str = "shaping") -> LinearBlock:
    """Shaping filter C_s = 1/(1 + s/wf) * (1 + s/(wc/a)) / (1 + s/(wc a))  (paper eq. ``shapefilter``)."""
    wc = hz_to_rad_s(_check_positive(f"{name}.wc_hz", wc_hz))
    wf = hz_to_rad_s(_check_positive(f"{name}.wf_hz", wf_hz))
    a = _check_positive(f"{name}.a", a)
    num = np.polymul([0.0, 1.0], [a / wc, 1.0])
    den = np.polymul([1.0 / wf, 1.0], [1.0 / (wc * a), 1.0])
    ss = StateSpace.from_tf(num, den, name)
    return LinearBlock(name, "shaping", ss, (("wc_hz", float(wc_hz)), ("wf_hz", float(wf_hz)), ("a", a)))


def custom_tf(num: Sequence[float], den: Sequence[float], name: str = "custom", role: str = "custom") -> LinearBlock:
    ss = StateSpace.from_tf(num, den, name)
    return LinearBlock(name, role, ss, ())


def second_order_lowpass(wn_hz: float, zeta: float, k: float = 1.0, name: str = "tf2") -> LinearBlock:
    """Second-order low-pass ``k wn^2 / (s^2 + 2 zeta wn s + wn^2)`` (real distinct poles for zeta > 1).

    Parameters
    ----------
    wn_hz : float
        Natural frequency in Hz (positive).
    zeta : float
        Damping ratio.
    k : float
        DC gain.
    name : str
        Block name.

    Returns
    -------
    LinearBlock
        The :func:`custom_tf` of that transfer function (role ``custom``, no parameters), so a
        design built from it quantises exactly as a hand-written ``tf`` block of the same
        coefficients does.
    """
    wn = hz_to_rad_s(_check_positive(f"{name}.wn_hz", wn_hz))
    return custom_tf([k * wn * wn], [1.0, 2 * zeta * wn, wn * wn], name=name)


def fore(wr_hz: float, gamma: float = 0.0, shaping: LinearBlock | None = None, name: str = "reset") -> ResetElement:
    """First-order reset element FORE = 1/(s/wr + 1) with A_rho = gamma."""
    wr = hz_to_rad_s(_check_positive(f"{name}.wr_hz", wr_hz))
    g = _check_gamma(f"{name}.gamma", gamma)
    ss = StateSpace(((-wr,),), (wr,), (1.0,), 0.0)
    return ResetElement(name, "fore", ss, g, shaping, (("wr_hz", float(wr_hz)), ("gamma", g)))


def clegg(gamma: float = 0.0, shaping: LinearBlock | None = None, name: str = "reset", ki: float = 1.0) -> ResetElement:
    """Clegg integrator ki/s with A_rho = gamma."""
    g = _check_gamma(f"{name}.gamma", gamma)
    ki = float(ki)
    if not math.isfinite(ki) or ki == 0.0:
        raise SpecError(f"{name}.ki", f"must be finite and non-zero, got {ki!r}", "a non-zero number")
    ss = StateSpace(((0.0,),), (ki,), (1.0,), 0.0)
    return ResetElement(name, "clegg", ss, g, shaping, (("ki", ki), ("gamma", g)))


def reset_element(A, B, C, D, gamma: float, shaping: LinearBlock | None = None, name: str = "reset") -> ResetElement:
    """General reset element from its base linear system (A_r, B_r, C_r, D_r)."""
    g = _check_gamma(f"{name}.gamma", gamma)
    try:
        a = np.asarray(A, dtype=float)
        b, c, d = (np.asarray(m, dtype=float) for m in (B, C, D))
    except (TypeError, ValueError, OverflowError) as exc:
        raise SpecError(f"{name}", f"state-space matrices are not arrays of numbers: {exc}",
                        "A n x n, B n, C n, D scalar") from None
    # the shapes are checked, not reshaped: a 3-D A of one element would otherwise pass as 1 x 1
    n = a.shape[0] if a.ndim == 2 else -1
    if a.ndim != 2 or a.shape != (n, n) or n == 0:
        raise SpecError(f"{name}.A", f"has shape {a.shape}", "a square n x n matrix, n >= 1")
    for key, m in (("B", b), ("C", c)):
        if m.size != n or m.ndim > 2 or (m.ndim == 2 and 1 not in m.shape):
            raise SpecError(f"{name}.{key}", f"has shape {m.shape}", f"{n} numbers (a vector as long as A)")
    if d.size != 1 or d.ndim > 2:
        raise SpecError(f"{name}.D", f"has shape {d.shape}", "one number")
    if not all(np.all(np.isfinite(m)) for m in (a, b, c, d)):
        raise SpecError(f"{name}", "state-space matrices must be finite", "finite numbers")
    ss = StateSpace.from_matrices(a, b, c, d)
    if not ss._round_trips():
        raise SpecError(f"{name}", "the state-space matrices span too wide a range: their poles or transfer "
                        "function overflow", "finite numbers of moderate range")
    return ResetElement(name, "reset", ss, g, shaping, (("gamma", g),))


#: The block kinds that named numbers describe, each with its one factory and the factory's numeric
#: parameters in order (a fuzz design's blocks are built through this table; a spec's block tables
#: call the same factories).  Reset kinds also take a ``shaping`` filter.
BLOCK_FACTORIES: dict[str, tuple[Callable[..., Block], tuple[str, ...]]] = {
    "lead": (lead, ("wd_hz", "wt_hz")),
    "lag": (lag, ("wi_hz",)),
    "pi": (pi, ("kp", "wi_hz")),
    "lowpass": (lowpass, ("wf_hz",)),
    "gain": (gain, ("k",)),
    "shaping": (shaping_filter, ("wc_hz", "wf_hz", "a")),
    "tf2": (second_order_lowpass, ("wn_hz", "zeta", "k")),
    "fore": (fore, ("wr_hz", "gamma")),
    "clegg": (clegg, ("gamma", "ki")),
}
#: Kinds of :data:`BLOCK_FACTORIES` that make a reset element.
RESET_FACTORY_KINDS = ("fore", "clegg")


def block_from_params(kind: str, name: str, params: Mapping[str, float],
                      shaping: LinearBlock | None = None) -> Block:
    """The block of ``kind`` made by its factory in :data:`BLOCK_FACTORIES`.

    Parameters
    ----------
    kind : str
        A key of :data:`BLOCK_FACTORIES`.
    name : str
        Block name (also the prefix of the fields the factory's errors name).
    params : Mapping[str, float]
        Exactly the kind's parameters.
    shaping : LinearBlock or None
        Shaping filter of a reset element; refused for a linear kind.

    Returns
    -------
    Block
        What the factory returns.

    Raises
    ------
    SpecError
        Unknown kind, missing or extra parameters, a shaping filter on a linear kind, or a value the
        factory refuses.
    """
    if kind not in BLOCK_FACTORIES:
        raise SpecError(f"{name}.kind", f"unknown block kind {kind!r}", ", ".join(BLOCK_FACTORIES))
    factory, keys = BLOCK_FACTORIES[kind]
    if set(params) != set(keys):
        raise SpecError(f"{name}.params", f"a {kind} block takes {', '.join(keys)}, got {', '.join(params) or 'none'}",
                        ", ".join(keys))
    kw = {k: params[k] for k in keys}
    if shaping is not None:
        if kind not in RESET_FACTORY_KINDS:
            raise SpecError(f"{name}.shaping", f"a {kind} block has no shaping filter", "shaping on fore, clegg only")
        kw["shaping"] = shaping
    return factory(**kw, name=name)


# ---------------------------------------------------------------------------------------------
# Sequences (paper TABLE T1)
# ---------------------------------------------------------------------------------------------

SEQUENCES: dict[int, tuple[str, ...]] = {
    1: ("lead", "reset", "lag"),
    2: ("lag", "reset", "lead"),
    3: ("reset", "lead", "lag"),
    4: ("lead", "lag", "reset"),
}
SEQUENCE_NAMES: dict[int, str] = {n: "-".join(p.capitalize() for p in parts) for n, parts in SEQUENCES.items()}
_NAME_TO_NUMBER = {v.lower(): k for k, v in SEQUENCE_NAMES.items()}
PART_ROLES = ("lead", "lag", "reset", "shaping", "lowpass", "gain", "custom")


def parse_sequence(value, field_name: str = "controller.sequence") -> tuple[str, ...]:
    """Sequence by number (1-4), by name ('Lead-Reset-Lag'), or as a list of part names."""
    allowed = "1, 2, 3, 4, " + ", ".join(repr(n) for n in SEQUENCE_NAMES.values()) + " or a list of part names"
    if isinstance(value, bool):
        raise SpecError(field_name, f"unknown sequence {value!r}", allowed)
    if isinstance(value, int):
        if value not in SEQUENCES:
            raise SpecError(field_name, f"unknown sequence number {value}", allowed)
        return SEQUENCES[value]
    if isinstance(value, str):
        key = value.strip().lower()
        if key.isdigit() and int(key) in SEQUENCES:
            return SEQUENCES[int(key)]
        if key in _NAME_TO_NUMBER:
            return SEQUENCES[_NAME_TO_NUMBER[key]]
        parts = tuple(p.strip().lower() for p in key.replace(",", "-").split("-") if p.strip())
        if len(parts) > 1:
            return parse_sequence(list(parts), field_name)
        raise SpecError(field_name, f"unknown sequence {value!r}", allowed)
    if isinstance(value, (list, tuple)):
        if not value:
            raise SpecError(field_name, "empty sequence", allowed)
        parts = []
        for i, p in enumerate(value):
            if not isinstance(p, str) or not p.strip():
                raise SpecError(f"{field_name}[{i}]", f"part name must be a non-empty string, got {p!r}", allowed)
            parts.append(p.strip().lower())
        return tuple(parts)
    raise SpecError(field_name, f"unknown sequence {value!r}", allowed)


def sequence_number(parts: Sequence[str]) -> int | None:
    for n, p in SEQUENCES.items():
        if tuple(parts) == p:
            return n
    return None


@dataclass(frozen=True)
class Controller:
    """An ordered series of blocks: u_0 = e, u_{i+1} = block_i(u_i), controller output = u_N."""

    name: str
    blocks: tuple[Block, ...]

    def __post_init__(self):
        if not self.blocks:
            raise SpecError("controller.sequence", "a controller needs at least one block", "one or more blocks")
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise SpecError("controller.sequence", f"block names must be unique, got {names}", "distinct names")

    @property
    def reset_elements(self) -> tuple[ResetElement, ...]:
        return tuple(b for b in self.blocks if b.is_reset)

    @property
    def order(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.blocks)

    @property
    def sequence_name(self) -> str:
        return "-".join(b.name.capitalize() for b in self.blocks)

    def linear_equivalent(self) -> StateSpace:
        """Series of all base linear systems (resets ignored): the 'base linear controller'."""
        ss = StateSpace((), (), (), 1.0)
        for b in self.blocks:
            ss = ss.series(b.ss)
        return ss

    def split_at_reset(self) -> tuple[StateSpace, ResetElement, StateSpace]:
        """C_L1, the (single) reset element and C_L2 of paper Fig. F-01."""
        idx = [i for i, b in enumerate(self.blocks) if b.is_reset]
        if len(idx) != 1:
            raise SpecError("controller.sequence", f"HOSIDF of a sequence needs exactly one reset element, got {len(idx)}",
                            "exactly one reset element")
        k = idx[0]
        l1 = StateSpace((), (), (), 1.0)
        for b in self.blocks[:k]:
            l1 = l1.series(b.ss)
        l2 = StateSpace((), (), (), 1.0)
        for b in self.blocks[k + 1:]:
            l2 = l2.series(b.ss)
        return l1, self.blocks[k], l2


def build_controller(parts: dict[str, Block], order: Sequence[str], name: str = "controller") -> Controller:
    blocks = []
    for i, p in enumerate(order):
        if p not in parts:
            raise SpecError(f"controller.sequence[{i}]", f"unknown block {p!r}",
                            ", ".join(sorted(parts)) or "no blocks defined")
        blocks.append(parts[p])
    return Controller(name, tuple(blocks))


# ---------------------------------------------------------------------------------------------
# The paper's design (TABLE "Parameters of controller") and plant
# ---------------------------------------------------------------------------------------------

PAPER_KP = 3980.0


@dataclass(frozen=True)
class PiCgLpDesign:
    """PI+CgLp of the paper: Kp(1 + wi/s) * (1 + s/wd)/(1 + s/wt) * 1/(s/wr + 1)^gamma.

    ``kp`` is in the controller's own units (volts of actuator per metre of error unless the plant
    scaling says otherwise; see ``resetfx.model.plant``).  Shaping filter: wf = 2 wc, a from eq. ``aaa``.
    """

    wc_hz: float = 100.0
    wd_hz: float = 25.0
    wt_hz: float = 600.0
    wr_hz: float = 15.43
    wi_hz: float = 10.0
    gamma: float = 0.0
    kp: float = PAPER_KP
    alpha: float = 1.62
    wf_hz: float = 200.0
    a: float = 1.62

    def parts(self, shaping: bool = False) -> dict[str, Block]:
        shp = shaping_filter(self.wc_hz, self.wf_hz, self.a) if shaping else None
        return {
            "lead": lead(self.wd_hz, self.wt_hz),
            "lag": pi(self.kp, self.wi_hz),
            "reset": fore(self.wr_hz, self.gamma, shp),
        }

    def controller(self, sequence=1, shaping: bool = False) -> Controller:
        order = parse_sequence(sequence)
        n = sequence_number(order)
        label = f"seq{n}" if n else "_".join(order)
        return build_controller(self.parts(shaping), order, name=f"picglp_{label}{'_shaping' if shaping else ''}")


PAPER_PLANT_DEN = (1.077e-4, 0.0049, 4.2218)


def paper_plant_ss() -> StateSpace:
    """P(s) = 1/(1.077e-4 s^2 + 0.0049 s + 4.2218), in the paper's (unstated) units."""
    return StateSpace.from_tf([1.0], list(PAPER_PLANT_DEN), "plant")
