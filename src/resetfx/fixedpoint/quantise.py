"""Range analysis, word-length selection and the builder of the quantised IR.

Owns the step  discrete controller + word-length policy  ->  :class:`resetfx.fixedpoint.ir.ControllerIR`.

Range analysis and range proof
------------------------------
The input is the error in encoder counts, saturated into the input format
(``-2^(b-1) <= e <= 2^(b-1) - 1``, so ``|e| <= 2^(b-1)``).  Blocks are realised in real modal form
(:mod:`resetfx.model.discretise`: first-order recursions for real poles, 2x2 rotation blocks for
complex pairs).  :func:`analyse_ranges` bounds every signal in real units from the float
coefficients, with the l1 norms of :func:`resetfx.fixedpoint.range_proof.group_series`; these bounds
only pick the first formats.

States with ``|lambda| >= 1`` (the PI's integrator) have no bound: they get an anti-windup clamp.
Their register's saturating node clamps to ``+-clamp`` with ``clamp = integrator_headroom x DAC full
scale`` seen through the DC gain of the blocks after them (:attr:`resetfx.fixedpoint.ir.Register.clamp`),
and the report marks them ``can saturate``.  Everything downstream is bounded from that clamp: the
limit the analysis assumes is the limit the IR enforces.

The *proof* is :func:`resetfx.fixedpoint.range_proof.prove_bounds` on the integer IR itself (the
quantised coefficients, shifts and rounding errors).  A register whose proven bound exceeds its
format gets one more integer bit and the IR is rebuilt; the bound stored in the IR (and printed in
the generated headers) is the proven one.

Fraction bits: a policy gives word lengths (signals, states, coefficients); fraction bits are what
is left after the integer bits.  :func:`resetfx.flow.compare.choose_policy` searches the cheapest word
length that meets an error budget.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from resetfx.model import exact
from resetfx.model.discretise import DiscreteController, DiscreteSS
from resetfx.core.errors import FormatError, SpecError
from resetfx.fixedpoint.arithmetic import (ACC_MAGNITUDE_LIMIT_BITS, MAX_WORD_BITS, Overflow, QFormat,
                                           Rounding, accumulator_bits, accumulator_bound, coefficient_format,
                                           int_bits_for, quantise_value)
from resetfx.fixedpoint.ir import BlockInfo, ControllerIR, Node, Register, ResetTest, Step, Term
from resetfx.fixedpoint.mac_pipeline import MAC_STAGES, pipeline_macs
from resetfx.fixedpoint.range_proof import group_series, prove_bounds
from resetfx.fixedpoint.tunable import TunableGain, coef_register, gain_node, normalised


@dataclass(frozen=True)
class WordLengthPolicy:
    """Word lengths and modes of the fixed-point controller.

    ``overrides`` maps register names to formats the user wants instead of the chosen ones.
    ``wrap_ok`` names the overridden registers that may wrap: with ``overflow = WRAP`` an override
    narrower than the register's proven bound is refused unless it is listed here.

    Attributes
    ----------
    signal_bits, state_bits, coef_bits : int
        Word lengths of block signals, block states and coefficients, bits.
    rounding : Rounding
        Rounding of every requantisation.
    overflow : Overflow
        Saturate or wrap on overflow.
    input_bits : int
        Error counts saturate to [-2^(input_bits - 1), 2^(input_bits - 1) - 1].
    dac_bits : int
        DAC code width, bits.
    integrator_headroom : float
        Anti-windup clamp of integrators, in DAC full scales.
    zeno_guard : bool
        No reset in the sample after a reset (the float reference follows the same law).
    overrides : tuple of (str, QFormat)
        Register formats the user fixes.
    wrap_ok : tuple of str
        Overridden registers allowed to wrap.
    mac_stages : int
        Clock cycles of a multiply-accumulate: 1, or 2 (products in one step, sum, rounding and
        fit in the next: :func:`resetfx.fixedpoint.mac_pipeline.pipeline_macs`; the same numbers,
        a longer schedule).
    """

    signal_bits: int = 32
    state_bits: int = 32
    coef_bits: int = 24
    rounding: Rounding = Rounding.HALF_UP
    overflow: Overflow = Overflow.SATURATE
    input_bits: int = 14
    dac_bits: int = 16
    integrator_headroom: float = 2.0
    zeno_guard: bool = True
    overrides: tuple[tuple[str, QFormat], ...] = ()
    wrap_ok: tuple[str, ...] = ()
    mac_stages: int = 1

    def __post_init__(self):
        if isinstance(self.mac_stages, bool) or self.mac_stages not in MAC_STAGES:
            raise SpecError("hardware.mac_stages", f"{self.mac_stages!r} out of range", " or ".join(map(str, MAC_STAGES)))
        for name in ("signal_bits", "state_bits", "coef_bits"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not (4 <= v <= MAX_WORD_BITS):
                raise SpecError(f"fixed_point.{name}", f"word length {v!r} out of range", f"4..{MAX_WORD_BITS}")
        if not isinstance(self.input_bits, int) or not (2 <= self.input_bits <= 32):
            raise SpecError("fixed_point.input_bits", f"{self.input_bits!r} out of range", "2..32")
        if not isinstance(self.dac_bits, int) or not (2 <= self.dac_bits <= 32):
            raise SpecError("actuator.dac_bits", f"{self.dac_bits!r} out of range", "2..32")
        if not (isinstance(self.integrator_headroom, (int, float)) and 1.0 <= self.integrator_headroom <= 1e6):
            raise SpecError("fixed_point.integrator_headroom", f"{self.integrator_headroom!r} out of range", "1..1e6")

    @property
    def reset_law(self) -> tuple[bool, bool]:
        """``(zero_test, zeno_guard)`` of the reset tests :func:`build_ir` writes (it always tests for
        an exactly zero trigger); the law of a float reference for this policy's IRs."""
        return True, bool(self.zeno_guard)

    @property
    def input_max(self) -> int:
        """Largest error count of the input format (the smallest is ``-input_max - 1``)."""
        return (1 << (self.input_bits - 1)) - 1

    @property
    def dac_max(self) -> int:
        return (1 << (self.dac_bits - 1)) - 1

    def label(self) -> str:
        mac = f"-mac{self.mac_stages}" if self.mac_stages != 1 else ""
        return f"s{self.signal_bits}x{self.state_bits}c{self.coef_bits}-{self.rounding.value}-{self.overflow.value}{mac}"


#: Named word-length policies users can pick by name.
POLICIES = {
    "wide": WordLengthPolicy(signal_bits=40, state_bits=40, coef_bits=20),
    "default": WordLengthPolicy(),
    "compact": WordLengthPolicy(signal_bits=24, state_bits=28, coef_bits=18),
    "dsp48": WordLengthPolicy(signal_bits=25, state_bits=25, coef_bits=18),
}


# ---------------------------------------------------------------------------------------------
# Real-valued range analysis
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RangeReport:
    """Bound (real units) of every signal; ``saturating`` lists the anti-windup-clamped states."""

    bounds: tuple[tuple[str, float], ...]
    saturating: tuple[str, ...]

    def as_dict(self) -> dict[str, float]:
        return dict(self.bounds)


def _diag_ok(ss: DiscreteSS) -> bool:
    n = ss.order
    return n <= 1 or all(ss.Ad[i][j] == 0.0 for i in range(n) for j in range(n) if i != j)


def _dc_gain(ss: DiscreteSS) -> float:
    return exact.dc_gain(ss.Ad, ss.Bd, ss.Cd, ss.Dd)


def _block_ranges(ss: DiscreteSS, U: float, name: str, reset: bool, sat_limits: list[float] | None):
    """State and output bounds of one block for |u| <= U.  ``sat_limits[j]`` gives the clamp used
    for a non-contracting state j.  Element-wise float arithmetic in a fixed order only (no BLAS):
    the same bounds on every CPU.  The l1 norms hold with resets too (a reset scales every state
    by one gamma, which commutes with A: :mod:`resetfx.fixedpoint.range_proof`)."""
    if ss.order == 0:
        return [], abs(ss.Dd) * U, []
    A, B, C, D = ss.Ad, ss.Bd, ss.Cd, ss.Dd
    n = ss.order
    if not _diag_ok(ss):
        rho = exact.spectral_radius(A)
        if rho >= 1.0:
            raise FormatError(f"{name}: block has a pole on or outside the unit circle and is not diagonal; "
                              f"range analysis needs a modal realisation or explicit formats")
        probes = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)] + [list(C)]
        series = group_series(A, [[b] for b in B], probes)
        if not all(math.isfinite(r[0]) for r in series.l1):
            raise FormatError(f"{name}: the impulse response of this block decays too slowly to bound its range "
                              f"(a pole within 1e-6 of the unit circle); give its formats explicitly")
        X = [series.l1[i][0] * U for i in range(n)]
        return X, series.l1[n][0] * U + abs(D) * U, []
    X, sat = [], []
    for j in range(n):
        lam, b = A[j][j], B[j]
        if abs(lam) < 1.0:
            X.append(abs(b) * U / (1.0 - abs(lam)))
        else:
            if sat_limits is None:
                raise FormatError(f"{name}: state {j} has |lambda| = {abs(lam):.6g} >= 1 and no saturation limit")
            X.append(sat_limits[j])
            sat.append(j)
    Y = math.fsum(abs(c) * x for c, x in zip(C, X)) + abs(D) * U
    return X, Y, sat


def analyse_ranges(dc: DiscreteController, policy: WordLengthPolicy, out_gain: float = 1.0) -> RangeReport:
    """Guaranteed bound of every signal of ``dc`` for |e| <= policy.input_max (see module doc).

    ``out_gain`` is the smallest ``|gain|`` between the last block and the DAC (a run-time gain's
    smallest value, :mod:`resetfx.fixedpoint.tunable`): the anti-windup clamps are computed for it,
    so an integrator can drive the DAC to its headroom at every gain of the interval.

    Each bound is rounded outward to :data:`resetfx.model.exact.BOUND_DIGITS` significant digits as soon
    as it is computed (:func:`resetfx.model.exact.snap_up`), and the next block is bounded from the
    rounded value: the formats chosen from these bounds, and the bounds stored in the IR, are the
    same on every machine."""
    U = float(policy.input_max + 1)     # the input node saturates to [-2^(b-1), 2^(b-1) - 1]
    bounds: list[tuple[str, float]] = [("e", U)]
    saturating: list[str] = []
    for i, b in enumerate(dc.blocks):
        if b.is_reset and b.shaping is not None:
            Xs, Ys, _ = _block_ranges(b.shaping, U, f"{b.name}.shaping", False, None)
            bounds += [(f"{b.name}_sx{j}", exact.snap_up(x)) for j, x in enumerate(Xs)] + [(f"{b.name}_s", exact.snap_up(Ys))]
        limits = None
        A, C = b.ss.Ad, b.ss.Cd
        if b.ss.order and _diag_ok(b.ss) and any(abs(A[j][j]) >= 1.0 for j in range(b.ss.order)):
            down = float(out_gain)
            for nb in dc.blocks[i + 1:]:
                down *= abs(_dc_gain(nb.ss))
            if not math.isfinite(down) or down <= 0:
                down = 1.0
            need = policy.integrator_headroom * policy.dac_max / down
            limits = [need / abs(C[j]) if abs(C[j]) > 0 else need for j in range(b.ss.order)]
        X, Y, sat = _block_ranges(b.ss, U, b.name, b.is_reset, limits)
        X, Y = [exact.snap_up(x) for x in X], exact.snap_up(Y)
        bounds += [(f"{b.name}_x{j}", x) for j, x in enumerate(X)] + [(f"{b.name}_y", Y)]
        saturating += [f"{b.name}_x{j}" for j in sat]
        U = Y
    return RangeReport(tuple(bounds), tuple(saturating))


# ---------------------------------------------------------------------------------------------
# IR builder
# ---------------------------------------------------------------------------------------------

def _fmt_for(bound: float, word_bits: int, extra_int: int = 0) -> QFormat:
    ib = int_bits_for(bound * (1.0 + 2.0 ** -20)) + extra_int if bound > 0 else 2 + extra_int
    return QFormat(word_bits, word_bits - ib)


def _make_node(dst: str, real_terms, regs: dict[str, Register], policy: WordLengthPolicy, label: str,
               rounding: Rounding, overflow: Overflow, when: str = "") -> Node:
    """dst = sum c * src, coefficients quantised at policy.coef_bits (round half up), the
    accumulator fraction chosen as fine as the 64-bit rule allows."""
    dst_fmt = regs[dst].fmt
    real_terms = [(float(c), s) for c, s in real_terms if float(c) != 0.0]
    prefs = []
    for c, s in real_terms:
        cf = coefficient_format(c, policy.coef_bits)
        ci = quantise_value(c, cf, Rounding.HALF_UP, Overflow.SATURATE)
        # Coefficients that are exact with fewer fraction bits (1.0, 0.5, integers) keep only the
        # bits they need: smaller accumulators and a readable schedule (1*e instead of 4194304*e).
        while ci != 0 and ci % 2 == 0 and cf.frac_bits > -64:
            ci //= 2
            cf = QFormat(cf.word_bits, cf.frac_bits - 1)
        prefs.append((c, s, cf))
    if not prefs:
        return Node(dst, (), dst_fmt.frac_bits, accumulator_bits(0, f"node {dst}"), 0, rounding, overflow, when, label)
    F = max(cf.frac_bits + regs[s].fmt.frac_bits for c, s, cf in prefs)
    while True:
        terms = []
        for c, s, cf in prefs:
            sf = regs[s].fmt
            cfrac = min(cf.frac_bits, F - sf.frac_bits)
            cfmt = QFormat(cf.word_bits, cfrac)
            ci = quantise_value(c, cfmt, Rounding.HALF_UP, Overflow.SATURATE)
            align = F - cfrac - sf.frac_bits
            terms.append(Term(ci, cfmt, s, align, c))
        bound = accumulator_bound((t.coef, regs[t.src].fmt, t.align) for t in terms)
        if bound <= (1 << ACC_MAGNITUDE_LIMIT_BITS):
            break
        F -= 1
        if F < dst_fmt.frac_bits - 64:
            raise FormatError(f"node {dst}: no accumulator format fits 64 bits")
    terms = tuple(t for t in terms if t.coef != 0)
    shift = F - dst_fmt.frac_bits
    if shift < 0:
        bound <<= -shift
        if bound > (1 << ACC_MAGNITUDE_LIMIT_BITS):
            raise FormatError(f"node {dst}: left shift by {-shift} bits would exceed the 64-bit accumulator; "
                              f"use a coarser format for {dst}")
    # acc_bits covers the left-shifted value too (the IR format has always sized it so)
    return Node(dst, terms, F, accumulator_bits(bound, f"node {dst}"), shift, rounding, overflow, when, label)


def build_ir(dc: DiscreteController, policy: WordLengthPolicy = WordLengthPolicy(),
             _extra: dict[str, int] | None = None, tunable: TunableGain | None = None) -> ControllerIR:
    """Quantise ``dc`` under ``policy``; formats from the range analysis, then proved on the IR.

    Parameters
    ----------
    dc : DiscreteController
        The float64 discrete controller (counts -> DAC codes).
    policy : WordLengthPolicy
        Word lengths, rounding, overflow and the reset law's Zeno guard.
    tunable : TunableGain, optional
        A gain of ``dc`` (its value ``tunable.nominal``) to make a run-time coefficient register:
        taken out of the controller and applied in front of the DAC (:mod:`resetfx.fixedpoint.tunable`).

    Returns
    -------
    ControllerIR
        The quantised IR; every register's bound proven on the quantised arithmetic.

    Raises
    ------
    FormatError
        A register does not fit the policy's words, or an accumulator exceeds 64 bits."""
    extra = dict(_extra or {})
    if tunable is not None:
        dc = normalised(dc, tunable)
    for _attempt in range(12):
        ir = _build_once(dc, policy, extra, tunable)
        proven = prove_bounds(ir)
        bumped = False
        bumped_names = set()
        for r in ir.registers:
            if r.role in ("state", "signal", "trigger") and not r.can_saturate and r.name not in dict(policy.overrides):
                if not math.isfinite(proven[r.name]):
                    raise FormatError(f"{r.name}: no range bound can be proven on the quantised IR (a group of "
                                      f"states whose quantised poles are not strictly inside the unit circle, or a "
                                      f"reset that does not scale all of its block's states alike); raise "
                                      f"fixed_point.coef_bits or give its format explicitly")
                if proven[r.name] > r.fmt.max_int:
                    extra[r.name] = extra.get(r.name, 0) + 1
                    bumped = True
                    bumped_names.add(r.name)
        if not bumped:
            _check_wrapping_overrides(ir, policy, proven)
            return pipelined(_with_proven_bounds(ir, proven), policy.mac_stages)
    raise FormatError(f"range analysis did not converge: {', '.join(sorted(bumped_names))} keep growing; with "
                          f"fixed_point.coef_bits = {policy.coef_bits} a quantised pole may sit on or outside the unit "
                          f"circle: raise fixed_point.coef_bits (or the block itself is unstable)")


def pipelined(ir: ControllerIR, mac_stages: int) -> ControllerIR:
    """``ir`` with its multiply-accumulates in ``mac_stages`` clock cycles, every bound proven.

    Parameters
    ----------
    ir : ControllerIR
        A quantised controller as :func:`build_ir` returns it for ``mac_stages = 1``.
    mac_stages : int
        1 (``ir`` itself) or 2 (:func:`resetfx.fixedpoint.mac_pipeline.pipeline_macs`).

    Returns
    -------
    ControllerIR
        The same arithmetic in a longer schedule; the proof substitutes the products, so every
        register keeps its bound, and the product registers get theirs.
    """
    if mac_stages == 1:
        return ir
    piped = pipeline_macs(ir, mac_stages)
    return _with_proven_bounds(piped, prove_bounds(piped))


def _with_proven_bounds(ir: ControllerIR, proven: dict[str, float]) -> ControllerIR:
    """The IR with every register's ``bound`` (real units) set to its proven bound, rounded outward
    to :data:`resetfx.model.exact.BOUND_DIGITS` digits (the same text on every machine)."""
    regs = []
    for r in ir.registers:
        b = proven.get(r.name, 0.0)
        if r.role in ("input", "output"):
            # bounded by the format itself: the exact integer, not rounded outward
            regs.append(replace(r, bound=math.ldexp(float(r.fmt.max_abs), -r.fmt.frac_bits)))
        elif r.role in ("state", "signal", "trigger", "product") and math.isfinite(b):
            regs.append(replace(r, bound=exact.snap_up(math.ldexp(b, -r.fmt.frac_bits))))
        else:
            regs.append(r)
    return replace(ir, registers=tuple(regs))


def _check_wrapping_overrides(ir: ControllerIR, policy: WordLengthPolicy, proven: dict[str, float]) -> None:
    """An override narrower than its register's proven bound, written by a wrapping node, would
    wrap in normal operation: refused unless the spec opts in with ``wrap = true``."""
    formats = dict(policy.overrides)
    for step in ir.steps:
        for op in step.ops:
            if not isinstance(op, Node) or op.overflow is not Overflow.WRAP or op.dst not in formats:
                continue
            fmt = ir.reg(op.dst).fmt
            # the bound of the value the node computes before fitting it (its sources' proven
            # bounds; an overridden register is itself bounded by its format)
            v = sum(ir.coef_bound(t) * proven[t.src] * 2.0 ** t.align for t in op.terms) * 2.0 ** (-op.shift)
            v += 1.0 if op.shift > 0 else 0.0
            if v > fmt.max_int and op.dst not in policy.wrap_ok:
                raise SpecError(f"fixed_point.overrides.{op.dst}", f"{fmt.q()} holds |value| <= {fmt.max_int} LSBs but "
                                f"the proven bound of {op.dst} is {v:.0f} LSBs, and overflow = \"wrap\" "
                                f"would wrap it", "a format holding the bound, or wrap = true in this override "
                                "to accept wrapping")


def _build_once(dc: DiscreteController, policy: WordLengthPolicy, extra: dict[str, int],
                tunable: TunableGain | None = None) -> ControllerIR:
    ranges = analyse_ranges(dc, policy, tunable.min_abs if tunable is not None else 1.0)
    rb = ranges.as_dict()
    overrides = dict(policy.overrides)
    regs: dict[str, Register] = {}
    order: list[str] = []

    def add(name, fmt, role, block="", bound=0.0, can_sat=False, clamp_real=0.0):
        clamp = 0
        if name in overrides:
            fmt = overrides[name]
            # a user format narrower than the proven range: the node can overflow (and is reported)
            can_sat = bool(can_sat or bound > fmt.max_value)
        if clamp_real > 0:
            # the anti-windup limit the analysis assumed, in LSBs (at most the format's own limit)
            clamp = min(int(math.ceil(clamp_real / fmt.lsb)), fmt.max_int, -fmt.min_int)
        regs[name] = Register(name, fmt, role, block, float(bound), can_sat, 0, clamp)
        order.append(name)

    def sig_fmt(name, bits):
        return _fmt_for(rb[name], bits, extra.get(name, 0))

    rnd, ovf = policy.rounding, policy.overflow
    add("e_raw", QFormat(32, 0), "raw_input")
    add("e", QFormat(policy.input_bits, 0), "input", bound=policy.input_max + 1)
    steps: list[Step] = [Step((_make_node("e", [(1.0, "e_raw")], regs, policy, "saturate error counts to the input format",
                                          Rounding.FLOOR, Overflow.SATURATE),), "input")]
    infos = []
    u = "e"
    for b in dc.blocks:
        A, B, C, D = b.ss.matrices()
        n = b.ss.order
        xs = [f"{b.name}_x{j}" for j in range(n)]
        for j, x in enumerate(xs):
            can_sat = x in ranges.saturating
            add(x, sig_fmt(x, policy.state_bits) if not can_sat else _fmt_for(rb[x], policy.state_bits), "state",
                b.name, rb[x], can_sat, rb[x] if can_sat else 0.0)
        y = f"{b.name}_y"
        add(y, sig_fmt(y, policy.signal_bits), "signal", b.name, rb[y])
        trig, flag, sign, sxs, gamma_int, gamma_fmt = "", "", "", [], 0, None
        if b.is_reset:
            flag, sign = f"{b.name}_flag", f"{b.name}_sign"
            add(sign, QFormat(2, 0), "sign", b.name)
            add(flag, QFormat(1, 0, signed=False), "flag", b.name)
            trig = u
            if b.shaping is not None:
                As, Bs, Cs, Ds = b.shaping.matrices()
                sxs = [f"{b.name}_sx{j}" for j in range(b.shaping.order)]
                for sx in sxs:
                    add(sx, sig_fmt(sx, policy.state_bits), "state", b.name, rb[sx])
                trig = f"{b.name}_s"
                add(trig, sig_fmt(trig, policy.signal_bits), "trigger", b.name, rb[trig])
                ops = [_make_node(trig, [(Cs[0, j], sxs[j]) for j in range(len(sxs))] + [(Ds[0, 0], u)], regs, policy,
                                  f"{b.name}: shaping filter output R_s (decides the resets)", rnd, ovf)]
                for j, sx in enumerate(sxs):
                    ops.append(_make_node(sx, [(As[j, k], sxs[k]) for k in range(len(sxs))] + [(Bs[j, 0], u)], regs,
                                          policy, f"{b.name}: shaping filter state {j}", rnd, ovf))
                steps.append(Step(tuple(ops), f"{b.name}: shaping filter"))
            zero_test, zeno_guard = policy.reset_law
            steps.append(Step((ResetTest(flag, trig, sign, zero_test, zeno_guard,
                                         f"{b.name}: zero-crossing test with Zeno guard"),), f"{b.name}: reset test"))
            gamma_fmt = QFormat(policy.coef_bits, policy.coef_bits - 2)
            gamma_int = quantise_value(b.gamma, gamma_fmt, Rounding.HALF_UP, Overflow.SATURATE)
            if b.gamma != 1.0 and n:
                rops = tuple(_make_node(x, [(b.gamma, x)], regs, policy,
                                        f"{b.name}: reset x <- gamma x", rnd, Overflow.SATURATE, when=flag) for x in xs)
                steps.append(Step(rops, f"{b.name}: reset jump"))
        ops = [_make_node(y, [(C[0, j], xs[j]) for j in range(n)] + [(D[0, 0], u)], regs, policy,
                          f"{b.name}: output", rnd, ovf)]
        for j, x in enumerate(xs):
            ops.append(_make_node(x, [(A[j, k], xs[k]) for k in range(n)] + [(B[j, 0], u)], regs, policy,
                                  f"{b.name}: state update {j}", rnd, Overflow.SATURATE if regs[x].can_saturate else ovf))
        steps.append(Step(tuple(ops), f"{b.name}: output and state update"))
        infos.append(BlockInfo(b.name, b.role, b.is_reset, tuple(xs), u, y, b.gamma if b.is_reset else 1.0, gamma_int,
                               gamma_fmt, trig, tuple(sxs), flag))
        u = y
    if tunable is not None:
        if tunable.name in regs:
            raise SpecError("controller.tunable", f"{tunable.name!r} is also a register of this design",
                            "a gain name that is no register name")
        regs[tunable.name] = coef_register(tunable, policy.coef_bits)
        order.append(tunable.name)
    add("dac", QFormat(policy.dac_bits, 0), "output", bound=policy.dac_max + 1)
    if tunable is None:
        dac_node = _make_node("dac", [(1.0, u)], regs, policy, "controller output to DAC code (saturating)",
                              rnd, Overflow.SATURATE)
    else:
        dac_node = gain_node(regs["dac"], regs[u], regs[tunable.name], tunable.nominal, rnd,
                             f"run-time gain {tunable.name} times the controller output, to DAC code (saturating)")
    steps.append(Step((dac_node,), "DAC code"))
    unknown = sorted(set(overrides) - set(regs))
    if unknown:
        raise SpecError(f"fixed_point.overrides.{unknown[0]}", "no register of that name in this design",
                        ", ".join(n for n in order if regs[n].role in ("state", "signal", "trigger")))
    meta = (("method", dc.method), ("policy", policy.label()), ("prewarp_hz", str(dc.prewarp_hz)),
            ("input_max_counts", str(policy.input_max)), ("dac_max_code", str(policy.dac_max)),
            ("sequence", "-".join(b.name for b in dc.blocks)))
    return ControllerIR(dc.name, dc.fs_hz, dc.method, tuple(regs[n] for n in order), tuple(steps), tuple(infos),
                        "e_raw", "dac", meta)
