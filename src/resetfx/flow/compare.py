"""Float vs fixed point: deviation, SQNR, pole/zero displacement, word-length sweep, fixed-point HOSIDF.

Owns everything that puts the bit-true controller (the IR run by :mod:`resetfx.emulation.emulate`) next to
the float64 discrete controller (:class:`resetfx.model.discretise.FloatController`) and next to the
continuous design (:mod:`resetfx.analysis.hosidf`):

* :func:`compare` - deviation of the DAC code from the float controller's output (max/RMS, in DAC
  counts and volts), SQNR, reset instants that differ, per-block pole/zero displacement and
  frequency responses of the quantised blocks;
* :func:`wordlength_sweep` and :func:`choose_policy` - total word length vs error, and the cheapest
  uniform word length meeting an error budget (default: within 1 DAC count on the test signals);
* :func:`fixed_point_hosidf` - drive the bit-true controller open loop with sinusoids and extract
  the steady-state harmonics by FFT, to set against the analytic HOSIDF (defined in
  :mod:`resetfx.flow.bit_true_hosidf`, with the choice of a test amplitude inside the linear
  range; re-exported here).

It computes and returns; the tables, files and figures of a comparison are
:mod:`resetfx.reports.compare_report` and :mod:`resetfx.reports.plots`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from resetfx.model.discretise import DiscreteController, DiscreteSS
from resetfx.emulation.emulate import run_controller
from resetfx.emulation.float_controller import run_float
from resetfx.model.hardware import DAC_LSB_20V
from resetfx.core.errors import FormatError, SpecError
from resetfx.fixedpoint.ir import ControllerIR, Node
from resetfx.fixedpoint.quantise import WordLengthPolicy, build_ir
from resetfx.fixedpoint.tunable import nominal_output_gain, normalised
from resetfx.flow.bit_true_hosidf import FixedHosidf, fixed_point_hosidf  # noqa: F401  (re-exported)
from resetfx.verification.inputs import budget_signals




# ---------------------------------------------------------------------------------------------
# Quantised blocks as real-valued state space (what the integers actually implement)
# ---------------------------------------------------------------------------------------------

def _node(ir: ControllerIR, dst: str, gated: bool = False) -> Node:
    for n in ir.nodes:
        if n.dst == dst and bool(n.when) == gated:
            return n
    raise KeyError(dst)


def quantised_block_ss(ir: ControllerIR, block: str, shaping: bool = False) -> DiscreteSS:
    """The discrete state space the IR's integer coefficients realise for ``block`` (real units):
    coefficient value = integer * 2**-coef_frac, exactly what the datapath multiplies by."""
    info = next((b for b in ir.blocks if b.name == block), None)
    if info is None:
        raise SpecError("block", f"no block {block!r} in the IR", ", ".join(b.name for b in ir.blocks))
    if shaping:
        states, out, u = list(info.shaping_states), info.trigger, info.input
    else:
        states, out, u = list(info.states), info.output, info.input
    n = len(states)

    def coefs(dst):
        nd = _node(ir, dst)
        row = np.zeros(n)
        d = 0.0
        for t in nd.terms:
            v = t.coef * t.coef_fmt.lsb
            # dst_int * 2**-f_dst = sum (c_int * 2**-f_c) * (src_int * 2**-f_src): in real units the
            # coefficient is c_int * 2**-f_c, whatever the align and shift
            if t.src in states:
                row[states.index(t.src)] += v
            elif t.src == u:
                d += v
        return row, d

    A = np.zeros((n, n))
    B = np.zeros(n)
    for j, x in enumerate(states):
        A[j], B[j] = coefs(x)
    C, D = coefs(out)
    return DiscreteSS.from_matrices(A, B, C, D, 1.0 / ir.fs_hz)


# ---------------------------------------------------------------------------------------------
# Comparison
# ---------------------------------------------------------------------------------------------

@dataclass
class SignalComparison:
    name: str
    n_samples: int
    max_dev_counts: float
    rms_dev_counts: float
    max_dev_v: float
    rms_dev_v: float
    sqnr_db: float
    resets_float: int
    resets_fixed: int
    reset_instants_differing: int
    first_reset_difference: int | None


@dataclass
class BlockDisplacement:
    block: str
    poles_float: list[complex]
    poles_fixed: list[complex]
    zeros_float: list[complex]
    zeros_fixed: list[complex]
    max_pole_shift: float
    max_zero_shift: float
    dc_gain_error_rel: float


@dataclass
class ComparisonReport:
    policy: str
    signals: list[SignalComparison]
    blocks: list[BlockDisplacement]
    saturating_nodes: list[str]
    overflow_events: dict[str, int]

    @property
    def max_dev_counts(self) -> float:
        return max(s.max_dev_counts for s in self.signals)


def _float_dac(y: np.ndarray, dac_max: int) -> np.ndarray:
    """The float controller's output seen through an ideal DAC of the same code range (no rounding):
    deviations then include the fixed path's final rounding, as the budget intends."""
    return np.clip(y, -dac_max - 1, dac_max)


def _pair_dist(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) == 0 and len(b) == 0:
        return 0.0
    if len(a) != len(b):
        return math.inf
    # greedy matching (orders are tiny)
    b = list(b)
    worst = 0.0
    for x in a:
        j = int(np.argmin([abs(x - y) for y in b]))
        worst = max(worst, abs(x - b[j]))
        b.pop(j)
    return worst


def float_runs(dc: DiscreteController, signals: dict[str, np.ndarray], reset_law: tuple[bool, bool] = (True, True)
               ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Float controller output and reset log for each signal (computed once, reused by sweeps).
    ``reset_law`` = ``(zero_test, zeno_guard)``: the IR's (``ir.reset_law``) or the policy's
    (``policy.reset_law``), so that the float reference resets by the same law as the integers."""
    zero_test, zeno_guard = reset_law
    # compiled: the same arithmetic as FloatController.run (bit for bit), 50-100x faster; it was
    # 80 % of every word-length search
    return {name: run_float(dc, e, zero_test, zeno_guard) for name, e in signals.items()}


def compare(dc: DiscreteController, ir: ControllerIR, signals: dict[str, np.ndarray] | None = None,
            dac_lsb_v: float = DAC_LSB_20V, floats: dict | None = None) -> ComparisonReport:
    """Fixed (``ir``) vs float (``dc``) on ``signals`` (default :func:`resetfx.verification.inputs.budget_signals`).  ``floats``
    (from :func:`float_runs`) must have been run with ``ir.reset_law``.

    Parameters
    ----------
    dc : DiscreteController
        The float64 reference controller.
    ir : ControllerIR
        The quantised controller.
    signals : dict of str to ndarray, optional
        Named input signals in error counts (default: the budget signals).
    dac_lsb_v : float
        Volts per DAC count, to express deviations in volts.
    floats : dict, optional
        Float runs already computed by :func:`float_runs` (reused by the word-length search).

    Returns
    -------
    ComparisonReport
        Per-signal deviation (DAC counts), SQNR (dB) and the pole/zero displacement of every block."""
    signals = signals if signals is not None else budget_signals(dc.fs_hz)
    floats = floats if floats is not None else float_runs(dc, signals, ir.reset_law)
    dac_max = ir.reg(ir.output).fmt.max_int
    reset_cols = [i for i, b in enumerate(dc.blocks) if b.is_reset]
    out = []
    ovf_total: dict[str, int] = {}
    for name, e in signals.items():
        yf, rf = floats[name]
        tr = run_controller(ir, e)
        ref = _float_dac(yf, dac_max)
        dev = tr.dac.astype(float) - ref
        p_sig = float(np.mean(ref ** 2))
        p_err = float(np.mean(dev ** 2))
        rf_sel = rf[:, reset_cols].astype(int) if reset_cols else np.zeros((len(e), 0), int)
        diff = np.any(rf_sel != tr.resets, axis=1) if reset_cols else np.zeros(len(e), bool)
        first = int(np.argmax(diff)) if diff.any() else None
        out.append(SignalComparison(name, len(e), float(np.max(np.abs(dev))), float(np.sqrt(p_err)),
                                    float(np.max(np.abs(dev))) * dac_lsb_v, float(np.sqrt(p_err)) * dac_lsb_v,
                                    10 * math.log10(p_sig / p_err) if p_err > 0 and p_sig > 0 else math.inf,
                                    int(rf_sel.sum()), int(tr.resets.sum()), int(diff.sum()), first))
        for k, v in tr.overflow_events.items():
            ovf_total[k] = ovf_total.get(k, 0) + v
    blocks = []
    # an IR with a run-time gain realises the controller with that gain taken out of its last block
    # (resetfx.fixedpoint.tunable): its blocks are compared with the same normalised blocks
    g = nominal_output_gain(ir)
    for b in (dc if g == 1.0 else normalised(dc, g)).blocks:
        q = quantised_block_ss(ir, b.name)
        pf, pq = b.ss.poles(), q.poles()
        zf, zq = b.ss.zeros(), q.zeros()
        gf = b.ss.freq_response([1e-3])[0] if np.all(np.abs(pf - 1) > 1e-12) else b.ss.freq_response([2 * np.pi])[0]
        gq = q.freq_response([1e-3])[0] if np.all(np.abs(pf - 1) > 1e-12) else q.freq_response([2 * np.pi])[0]
        blocks.append(BlockDisplacement(b.name, list(pf), list(pq), list(zf), list(zq), _pair_dist(pf, pq), _pair_dist(zf, zq),
                                        float(abs(gq - gf) / max(abs(gf), 1e-300))))
    sat = [r.name for r in ir.registers if r.can_saturate]
    return ComparisonReport(ir.meta_dict().get("policy", ""), out, blocks, sat, ovf_total)


# ---------------------------------------------------------------------------------------------
# Word-length sweep and selection
# ---------------------------------------------------------------------------------------------

def uniform_policy(word_bits: int, base: WordLengthPolicy = WordLengthPolicy()) -> WordLengthPolicy:
    """Signals and states ``word_bits`` wide; coefficients as wide as the 64-bit products allow
    (at least 16, at most ``word_bits``)."""
    coef = min(word_bits, max(16, 62 - word_bits))
    return replace(base, signal_bits=word_bits, state_bits=word_bits, coef_bits=coef)


@dataclass
class SweepRow:
    word_bits: int
    total_bits: int
    max_dev_counts: float
    rms_dev_counts: float
    reset_instants_differing: int
    error: str = ""


def _sweep_row(dc, w, base, signals, floats, tunable=None) -> SweepRow:
    pol = uniform_policy(w, base)
    try:
        ir = build_ir(dc, pol, tunable=tunable)
    except FormatError as exc:
        return SweepRow(w, 0, math.inf, math.inf, 0, str(exc))
    rep = compare(dc, ir, signals, floats=floats)
    total = sum(r.fmt.word_bits for r in ir.registers if r.role in ("state", "signal", "trigger"))
    return SweepRow(w, total, rep.max_dev_counts, max(s.rms_dev_counts for s in rep.signals),
                    sum(s.reset_instants_differing for s in rep.signals))


def wordlength_sweep(dc: DiscreteController, words=range(16, 49, 2), base: WordLengthPolicy = WordLengthPolicy(),
                     signals: dict[str, np.ndarray] | None = None) -> list[SweepRow]:
    signals = signals if signals is not None else budget_signals(dc.fs_hz)
    # uniform_policy keeps base's Zeno guard: one float reference serves every word length
    floats = float_runs(dc, signals, base.reset_law)
    return [_sweep_row(dc, w, base, signals, floats) for w in words]


def choose_policy(dc: DiscreteController, budget_counts: float = 1.0, base: WordLengthPolicy = WordLengthPolicy(),
                  signals: dict[str, np.ndarray] | None = None, words=range(16, 49, 2),
                  tunable=None) -> tuple[WordLengthPolicy, list[SweepRow]]:
    """Cheapest uniform word length whose DAC codes stay within ``budget_counts`` of the float
    controller on ``signals`` (at the nominal value of the run-time gain ``tunable``, if any)."""
    if not (isinstance(budget_counts, (int, float)) and budget_counts > 0 and math.isfinite(budget_counts)):
        raise SpecError("fixed_point.error_budget_counts", f"{budget_counts!r} is not a positive number", "> 0 DAC counts")
    signals = signals if signals is not None else budget_signals(dc.fs_hz)
    floats = float_runs(dc, signals, base.reset_law)
    rows = []
    for w in words:
        row = _sweep_row(dc, w, base, signals, floats, tunable)
        rows.append(row)
        if row.max_dev_counts <= budget_counts:
            return uniform_policy(w, base), rows
    raise FormatError(f"no word length in {list(words)[0]}..{list(words)[-1]} bits meets the error budget of "
                      f"{budget_counts} DAC counts (best: {min(r.max_dev_counts for r in rows):.3g}); "
                      f"relax fixed_point.error_budget_counts")
