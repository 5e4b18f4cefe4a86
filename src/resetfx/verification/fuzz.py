"""Random-design fuzzing: emulator vs compiled C vs Verilator, bit for bit, on random valid designs.

Owns the *reliability* check of the whole flow.  A random but valid design is

* a random ordering of 1-4 linear blocks (lead, pure lag, PI, low-pass, gain, the shaping filter used
  as a linear block, a second-order low-pass with real poles) and 1-2 reset elements
  (FORE or Clegg, partial reset ``gamma`` in [-1, 1] with -1, 0 and 1 drawn on purpose, with or
  without a shaping filter deciding the reset instants);
* corner frequencies drawn log-uniformly in 0.1-5 kHz at ``fs = 20 kHz`` (every corner below fs/2;
  Clegg integrators and lags have an integrator pole, which the range analysis clamps);
* a random word-length policy (signals and states 16-48 bits, coefficients so that products stay
  within 64 bits), every rounding and overflow mode, random input/DAC widths, headroom, Zeno guard
  and discretisation method;
* optionally one register forced to a deliberately too-narrow format (``narrow``) so that the
  saturate and wrap paths really run;
* a random input family: long runs of zeros, full-scale steps, a sign flip every sample, small
  random (many resets), full-range random, raw int32 values beyond the input format, or a mix.

:func:`check_design` builds the IR (a :class:`~resetfx.core.errors.SpecError` or
:class:`~resetfx.core.errors.FormatError` from the builder means *rejected design*, not failure), runs
the numba emulator, checks it against :func:`resetfx.emulation.emulate.reference_run` on a prefix, then runs
the generated C (gcc) and, when asked, the generated Verilog (Verilator; many designs share one
build, see :func:`check_designs`), comparing the DAC code and every persisting register after every
sample.  :func:`run_fuzz` loops for a number of minutes and stores every failing design as a JSON
reproducer (the IR JSON, the input vector, the design and the seed) that :func:`replay` re-checks.

The generator draws through a tiny :class:`Source` interface, so the same code serves a
``numpy.random.Generator`` (:class:`RngSource`, the CLI run) and Hypothesis (:class:`DrawSource`,
:func:`design_strategy`; Hypothesis is imported only there, it is not a runtime dependency).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from resetfx.fixedpoint import ir_load
from resetfx.core import budget
from resetfx.emulation import emulate
from resetfx.model.blocks import Block, clegg, custom_tf, fore, gain, lag, lead, lowpass, pi, shaping_filter
from resetfx.model.controller import Controller
from resetfx.fixedpoint import ir as irmod
from resetfx.core.errors import FormatError, ResetfxError, SpecError
from resetfx.fixedpoint.arithmetic import Overflow, QFormat, Rounding, int_bits_for
from resetfx.fixedpoint.ir import ControllerIR

FS_HZ = 20_000.0
#: Corner frequencies are drawn log-uniformly in this band (Hz); all are below fs/2.
F_LO_HZ, F_HI_HZ = 100.0, 5_000.0
LINEAR_KINDS = ("lead", "lag", "pi", "lowpass", "gain", "shaping", "tf2")
RESET_KINDS = ("fore", "clegg")
SHAPING_KINDS = ("shaping", "lowpass", "lead")
INPUT_KINDS = ("mixed", "zeros", "steps", "flip", "small", "random", "beyond")
METHODS = ("tustin", "zoh", "matched")
TARGETS = ("c", "verilog")
#: Samples of every design checked by the plain-Python reference interpreter too.
REFERENCE_PREFIX = 1_000
#: Samples of a design's input on which the peak of a ``narrow`` register is measured.
NARROW_PROBE_SAMPLES = 20_000
REPRODUCER_FORMAT = "resetfx-fuzz-reproducer"
REPRODUCER_VERSION = 1


# ---------------------------------------------------------------------------------------------
# Sources of randomness
# ---------------------------------------------------------------------------------------------

class Source:
    """What the generator draws with.  Subclasses: :class:`RngSource`, :class:`DrawSource`."""

    def integer(self, lo: int, hi: int) -> int:  # inclusive
        raise NotImplementedError

    def real(self, lo: float, hi: float) -> float:
        raise NotImplementedError

    def choice(self, options: Sequence) -> Any:
        return options[self.integer(0, len(options) - 1)]

    def boolean(self, p_true: float = 0.5) -> bool:
        return self.real(0.0, 1.0) < p_true

    def log_real(self, lo: float, hi: float) -> float:
        return float(10.0 ** self.real(math.log10(lo), math.log10(hi)))


class RngSource(Source):
    """Draws from a ``numpy.random.Generator`` (deterministic for a given seed)."""

    def __init__(self, rng: np.random.Generator | int | Sequence[int]):
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    def integer(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi + 1))

    def real(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi)) if hi > lo else float(lo)


class DrawSource(Source):
    """Draws through Hypothesis' ``draw`` (so failing designs shrink).  Hypothesis is imported here
    only, when this class is used."""

    def __init__(self, draw):
        from hypothesis import strategies as st
        self._st = st
        self.draw = draw

    def integer(self, lo: int, hi: int) -> int:
        return int(self.draw(self._st.integers(lo, hi)))

    def real(self, lo: float, hi: float) -> float:
        if not hi > lo:
            return float(lo)
        return float(self.draw(self._st.floats(lo, hi, allow_nan=False, allow_infinity=False)))

    def choice(self, options: Sequence) -> Any:
        return self.draw(self._st.sampled_from(list(options)))

    def boolean(self, p_true: float = 0.5) -> bool:
        if p_true <= 0.0:
            return False
        if p_true >= 1.0:
            return True
        return bool(self.draw(self._st.booleans()))


# ---------------------------------------------------------------------------------------------
# The design description (plain data, JSON round trip)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BlockSpec:
    """One block of a fuzz design: ``kind`` (see :data:`LINEAR_KINDS`, :data:`RESET_KINDS`), its
    name and parameters (frequencies in Hz), and for reset elements the optional shaping filter."""

    kind: str
    name: str
    params: tuple[tuple[str, float], ...]
    shaping: "BlockSpec | None" = None

    @property
    def is_reset(self) -> bool:
        return self.kind in RESET_KINDS

    @property
    def has_states(self) -> bool:
        return self.kind != "gain"

    def p(self, key: str) -> float:
        return dict(self.params)[key]

    def build(self) -> Block:
        p = dict(self.params)
        shp = self.shaping.build() if self.shaping is not None else None
        k = self.kind
        if k == "lead":
            return lead(p["wd_hz"], p["wt_hz"], name=self.name)
        if k == "lag":
            return lag(p["wi_hz"], name=self.name)
        if k == "pi":
            return pi(p["kp"], p["wi_hz"], name=self.name)
        if k == "lowpass":
            return lowpass(p["wf_hz"], name=self.name)
        if k == "gain":
            return gain(p["k"], name=self.name)
        if k == "shaping":
            return shaping_filter(p["wc_hz"], p["wf_hz"], p["a"], name=self.name)
        if k == "tf2":
            wn = 2 * math.pi * p["wn_hz"]
            return custom_tf([p["k"] * wn * wn], [1.0, 2 * p["zeta"] * wn, wn * wn], name=self.name)
        if k == "fore":
            return fore(p["wr_hz"], p["gamma"], shp, name=self.name)
        if k == "clegg":
            return clegg(p["gamma"], shp, name=self.name, ki=p["ki"])
        raise SpecError(f"fuzz.blocks.{self.name}.kind", f"unknown kind {k!r}", ", ".join(LINEAR_KINDS + RESET_KINDS))

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "name": self.name, "params": [[k, float(v).hex()] for k, v in self.params]}
        if self.shaping is not None:
            d["shaping"] = self.shaping.to_dict()
        return d

    @staticmethod
    def from_dict(d: dict) -> "BlockSpec":
        return BlockSpec(d["kind"], d["name"], tuple((k, float.fromhex(v)) for k, v in d["params"]),
                         BlockSpec.from_dict(d["shaping"]) if d.get("shaping") else None)


@dataclass(frozen=True)
class FuzzDesign:
    """A random controller, its word-length policy and its input family: everything a check needs.

    ``narrow`` = (register, word_bits, int_bits_deficit): that register gets a format of
    ``word_bits`` bits with ``int_bits_deficit`` fewer integer bits than the peak it reaches on the
    design's input needs (:meth:`narrow_format`), so it overflows (saturates or wraps).
    """

    name: str
    blocks: tuple[BlockSpec, ...]
    fs_hz: float = FS_HZ
    method: str = "tustin"
    signal_bits: int = 32
    state_bits: int = 32
    coef_bits: int = 24
    rounding: str = "half_up"
    overflow: str = "saturate"
    input_bits: int = 14
    dac_bits: int = 16
    integrator_headroom: float = 2.0
    zeno_guard: bool = True
    narrow: tuple[str, int, int] | None = None
    input_kind: str = "mixed"
    input_seed: int = 0

    # -- the pipeline ------------------------------------------------------------------------
    def controller(self) -> Controller:
        return Controller(self.name, tuple(b.build() for b in self.blocks))

    def discrete(self):
        from resetfx.model.discretise import discretise
        return discretise(self.controller(), self.fs_hz, self.method)

    def policy(self, overrides: tuple = ()):
        from resetfx.fixedpoint.quantise import WordLengthPolicy
        return WordLengthPolicy(signal_bits=self.signal_bits, state_bits=self.state_bits, coef_bits=self.coef_bits,
                                rounding=Rounding(self.rounding), overflow=Overflow(self.overflow),
                                input_bits=self.input_bits, dac_bits=self.dac_bits,
                                integrator_headroom=self.integrator_headroom, zeno_guard=self.zeno_guard,
                                overrides=tuple(overrides),
                                # the narrowed register is meant to overflow: with overflow = wrap it wraps
                                wrap_ok=tuple(name for name, _ in overrides))

    def narrow_format(self, ir_without: ControllerIR) -> QFormat | None:
        """The too-narrow format of ``narrow``: ``int_bits_deficit`` fewer integer bits than the
        peak the register reaches, in the IR without the override, on the first
        :data:`NARROW_PROBE_SAMPLES` samples of this design's own input (so the narrowed register
        does overflow); ``word_bits`` bits.  None when the register stays at 0."""
        if self.narrow is None:
            return None
        reg, word, deficit = self.narrow
        chosen = ir_without.reg(reg).fmt
        tr = emulate.run_controller(ir_without, self.inputs(NARROW_PROBE_SAMPLES), probes=(reg,))
        peak = int(np.max(np.abs(tr.probes[reg]))) * chosen.lsb
        if peak == 0.0:
            return None
        int_bits = int_bits_for(peak) - int(deficit)      # may be <= 0: frac_bits > word_bits
        word = max(2, min(int(word), 48))
        return QFormat(word, word - int_bits)

    def build(self) -> tuple[ControllerIR, QFormat | None]:
        """Discretise and quantise; returns the IR and the format ``narrow`` forced (None when no
        register was narrowed).  Raises SpecError/FormatError for designs the flow refuses."""
        from resetfx.fixedpoint.quantise import build_ir
        dc = self.discrete()
        ir = build_ir(dc, self.policy())
        if self.narrow is None:
            return ir, None
        if self.narrow[0] not in ir._index:
            raise SpecError("fuzz.narrow", f"register {self.narrow[0]!r} does not exist", "a signal or state register")
        fmt = self.narrow_format(ir)
        if fmt is None:
            return ir, None
        return build_ir(dc, self.policy(((self.narrow[0], fmt),))), fmt

    def build_ir(self) -> ControllerIR:
        return self.build()[0]

    def inputs(self, n_samples: int) -> np.ndarray:
        return make_input(self.input_kind, n_samples, self.input_bits, self.input_seed)

    @property
    def register_names(self) -> tuple[str, ...]:
        """Signal and state registers the IR of this design will have (candidates for ``narrow``)."""
        out = []
        for b in self.blocks:
            if b.has_states:
                out.append(f"{b.name}_x0")
            out.append(f"{b.name}_y")
        return tuple(out)

    # -- JSON ----------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("blocks",)}
        d["blocks"] = [b.to_dict() for b in self.blocks]
        d["fs_hz"] = float(self.fs_hz).hex()
        d["integrator_headroom"] = float(self.integrator_headroom).hex()
        d["narrow"] = list(self.narrow) if self.narrow is not None else None
        return d

    @staticmethod
    def from_dict(d: dict) -> "FuzzDesign":
        kw = dict(d)
        kw["blocks"] = tuple(BlockSpec.from_dict(b) for b in d["blocks"])
        kw["fs_hz"] = float.fromhex(d["fs_hz"])
        kw["integrator_headroom"] = float.fromhex(d["integrator_headroom"])
        kw["narrow"] = tuple(d["narrow"]) if d.get("narrow") is not None else None
        return FuzzDesign(**kw)

    def describe(self) -> str:
        parts = []
        for b in self.blocks:
            ps = ", ".join(f"{k}={v:.4g}" for k, v in b.params)
            s = f"{b.kind}({ps})"
            if b.shaping is not None:
                s += f"[shaping {b.shaping.kind}({', '.join(f'{k}={v:.4g}' for k, v in b.shaping.params)})]"
            parts.append(s)
        narrow = f", narrow {self.narrow}" if self.narrow else ""
        return (f"{self.name}: {' -> '.join(parts)}; {self.method}, s{self.signal_bits}x{self.state_bits}"
                f"c{self.coef_bits} {self.rounding}/{self.overflow}, in {self.input_bits} b, dac {self.dac_bits} b, "
                f"zeno {self.zeno_guard}{narrow}; input {self.input_kind} seed {self.input_seed}")


# ---------------------------------------------------------------------------------------------
# The generator
# ---------------------------------------------------------------------------------------------

def _freq(src: Source, lo: float = F_LO_HZ, hi: float = F_HI_HZ) -> float:
    return src.log_real(lo, max(lo, hi))


def _gamma(src: Source) -> float:
    pick = src.integer(0, 6)
    if pick == 0:
        return -1.0
    if pick == 1:
        return 0.0
    if pick == 2:
        return 1.0
    return src.real(-1.0, 1.0)


def _signed(src: Source, lo_exp: float, hi_exp: float) -> float:
    v = 10.0 ** src.real(lo_exp, hi_exp)
    return -v if src.boolean(0.3) else v


def _linear_block(src: Source, kind: str, name: str) -> BlockSpec:
    if kind == "lead":
        wd = _freq(src, F_LO_HZ, F_HI_HZ / 1.5)
        wt = wd * src.log_real(1.5, max(1.5, min(50.0, F_HI_HZ / wd)))
        return BlockSpec(kind, name, (("wd_hz", wd), ("wt_hz", min(wt, F_HI_HZ))))
    if kind == "lag":
        return BlockSpec(kind, name, (("wi_hz", _freq(src)),))
    if kind == "pi":
        return BlockSpec(kind, name, (("kp", _signed(src, -1.0, 1.0)), ("wi_hz", _freq(src))))
    if kind == "lowpass":
        return BlockSpec(kind, name, (("wf_hz", _freq(src)),))
    if kind == "gain":
        return BlockSpec(kind, name, (("k", _signed(src, -1.5, 1.5)),))
    if kind == "shaping":
        wc = _freq(src, F_LO_HZ, F_HI_HZ / 1.2)
        a = src.real(1.05, max(1.05, min(3.0, F_HI_HZ / wc)))
        return BlockSpec(kind, name, (("wc_hz", wc), ("wf_hz", _freq(src)), ("a", a)))
    if kind == "tf2":
        # real distinct poles (zeta > 1): the modal realisation the range proof needs (complex
        # poles give a companion form whose interval bound diverges; the builder refuses those)
        return BlockSpec(kind, name, (("wn_hz", _freq(src, F_LO_HZ, 2_000.0)), ("zeta", src.real(1.1, 2.5)),
                                      ("k", _signed(src, -0.5, 0.5))))
    raise ValueError(kind)


def _reset_block(src: Source, kind: str, name: str) -> BlockSpec:
    shaping = None
    if src.boolean(0.5):
        shaping = _linear_block(src, src.choice(SHAPING_KINDS), f"{name}_shaping")
    if kind == "fore":
        return BlockSpec(kind, name, (("wr_hz", _freq(src)), ("gamma", _gamma(src))), shaping)
    return BlockSpec(kind, name, (("gamma", _gamma(src)), ("ki", 2 * math.pi * _freq(src))), shaping)


def random_design(src: Source | np.random.Generator | int, name: str = "fz0", *, narrow_prob: float = 0.25,
                  force_narrow: str | None = None, input_kind: str | None = None, method: str | None = None,
                  fs_hz: float = FS_HZ) -> FuzzDesign:
    """A random valid design (see the module docstring).

    ``force_narrow``: ``"state"``, ``"signal"`` or ``"any"`` always narrows a register of that kind
    (overflow tests); otherwise one is narrowed with probability ``narrow_prob``.  ``input_kind``
    and ``method`` fix those choices.
    """
    if not isinstance(src, Source):
        src = RngSource(src)
    n_lin, n_rst = src.integer(1, 4), src.integer(1, 2)
    kinds = [src.choice(LINEAR_KINDS) for _ in range(n_lin)] + [src.choice(RESET_KINDS) for _ in range(n_rst)]
    order = []
    remaining = list(range(len(kinds)))
    while remaining:
        order.append(remaining.pop(src.integer(0, len(remaining) - 1)))
    blocks = []
    for pos, i in enumerate(order):
        k = kinds[i]
        bname = f"b{pos}_{k}"
        blocks.append(_reset_block(src, k, bname) if k in RESET_KINDS else _linear_block(src, k, bname))
    signal_bits = src.integer(16, 48)
    state_bits = src.integer(16, 48)
    coef_bits = src.integer(8, max(8, min(40, 64 - max(signal_bits, state_bits))))
    design = FuzzDesign(
        name=name, blocks=tuple(blocks), fs_hz=fs_hz,
        method=method or src.choice(("tustin", "tustin", "zoh", "matched")),
        signal_bits=signal_bits, state_bits=state_bits, coef_bits=coef_bits,
        rounding=src.choice([r.value for r in Rounding]), overflow=src.choice([o.value for o in Overflow]),
        input_bits=src.integer(8, 20), dac_bits=src.integer(10, 20),
        integrator_headroom=src.real(1.0, 4.0), zeno_guard=src.boolean(0.8),
        input_kind=input_kind or src.choice(("mixed", "mixed", "mixed") + INPUT_KINDS[1:]),
        input_seed=src.integer(0, 2**31 - 1),
    )
    want = force_narrow if force_narrow is not None else ("any" if src.boolean(narrow_prob) else None)
    if want is not None:
        if want == "state":
            cands = [f"{b.name}_x0" for b in design.blocks if b.has_states]
        elif want == "signal":
            cands = [f"{b.name}_y" for b in design.blocks]
        else:
            cands = list(design.register_names)
        reg = src.choice(cands)
        design = replace(design, narrow=(reg, src.integer(6, 16), src.integer(4, 10)))
    return design


def design_strategy(**kwargs):
    """Hypothesis strategy of :class:`FuzzDesign` (kwargs as for :func:`random_design`)."""
    from hypothesis import strategies as st

    @st.composite
    def designs(draw):
        return random_design(DrawSource(draw), **kwargs)

    return designs()


# ---------------------------------------------------------------------------------------------
# Input families
# ---------------------------------------------------------------------------------------------

def _segment(kind: str, n: int, lo: int, hi: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "zeros":     # long runs of zeros with short bursts in between
        out = np.zeros(n, dtype=np.int64)
        k = 0
        while k < n:
            k += int(rng.integers(200, 3000))
            b = int(rng.integers(1, 40))
            out[k:k + b] = rng.integers(lo, hi + 1, size=len(out[k:k + b]))
            k += b
        return out
    if kind == "steps":     # full-scale steps, held long enough to saturate integrators and the DAC
        parts, k = [], 0
        while k < n:
            d = int(rng.integers(20, 3000))
            parts.append(np.full(d, int(rng.choice([hi, lo, 0, hi, lo, hi // 2])), dtype=np.int64))
            k += d
        return np.concatenate(parts)[:n]
    if kind == "flip":      # a sign flip every sample (the Zeno guard), small and full-scale
        a = int(rng.choice([1, 2, max(1, hi // 1000), hi]))
        out = np.full(n, a, dtype=np.int64)
        out[1::2] = -a if -a >= lo else lo
        return out
    if kind == "small":
        amp = int(rng.integers(1, max(2, min(hi, 200))))
        return rng.integers(-amp, amp + 1, size=n, dtype=np.int64)
    if kind == "random":
        return rng.integers(lo, hi + 1, size=n, dtype=np.int64)
    if kind == "beyond":    # raw int32 values outside the input format: the input node saturates them
        vals = np.array([2**31 - 1, -(2**31), hi + 1, lo - 1, 0, hi, lo], dtype=np.int64)
        out = rng.integers(lo, hi + 1, size=n, dtype=np.int64)
        mask = rng.random(n) < 0.3
        out[mask] = rng.choice(vals, size=int(mask.sum()))
        return out
    raise SpecError("fuzz.input_kind", f"unknown input family {kind!r}", ", ".join(INPUT_KINDS))


def make_input(kind: str, n_samples: int, input_bits: int, seed: int) -> np.ndarray:
    """``n_samples`` raw error counts (int64, within int32) of family ``kind``; deterministic."""
    # the one allocation sized by --samples or a reproducer's n_samples: bounded first
    n_samples = budget.check_count("fuzz.samples", n_samples, budget.MAX_FUZZ_SAMPLES)
    rng = np.random.default_rng(int(seed))
    hi = (1 << (int(input_bits) - 1)) - 1
    lo = -hi - 1
    if kind != "mixed":
        return _segment(kind, n_samples, lo, hi, rng)
    parts, k = [], 0
    base = ("zeros", "steps", "flip", "small", "random", "beyond")
    while k < n_samples:
        seg = base[int(rng.integers(0, len(base)))]
        d = int(rng.integers(500, 5000))
        parts.append(_segment(seg, d, lo, hi, rng))
        k += d
    return np.concatenate(parts)[:n_samples]


# ---------------------------------------------------------------------------------------------
# Checks
# ---------------------------------------------------------------------------------------------

@dataclass
class FuzzResult:
    """Outcome of one design.

    ``status``: ``"equal"`` (every target bit-exact), ``"rejected"`` (the flow refused the design:
    SpecError/FormatError while building the IR; not a failure), ``"mismatch"`` (a target differs
    from the emulator) or ``"error"`` (a target could not run a valid IR: compile error, crash,
    sanitizer report, an exception in code generation).  ``samples_compared`` counts, per target,
    samples compared bit for bit (``"reference"`` is the numba kernel vs the Python interpreter).
    """

    design: FuzzDesign | None
    status: str
    reason: str = ""
    n_samples: int = 0
    samples_compared: dict[str, int] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    overflow_events: dict[str, int] = field(default_factory=dict)
    n_resets: int = 0
    ir: ControllerIR | None = None
    vector: np.ndarray | None = None
    seconds: float = 0.0
    narrow_format: QFormat | None = None

    @property
    def ok(self) -> bool:
        return self.status in ("equal", "rejected")

    @property
    def failed(self) -> bool:
        return self.status in ("mismatch", "error")

    def describe(self) -> str:
        head = f"{self.status.upper()}: {self.design.describe() if self.design else (self.ir.name if self.ir else '?')}"
        lines = [head]
        if self.reason:
            lines.append(f"  reason: {self.reason}")
        if self.samples_compared:
            lines.append("  compared: " + ", ".join(f"{k} {v} samples" for k, v in self.samples_compared.items()))
        for t, msg in self.failures.items():
            lines.append(f"  [{t}] " + msg.replace("\n", "\n    "))
        return "\n".join(lines)


def _compare_traces(a: emulate.ControllerTrace, b: emulate.ControllerTrace) -> str | None:
    """None when two emulator traces agree on everything; else what differs first."""
    if not np.array_equal(a.dac, b.dac):
        k = int(np.argmax(a.dac != b.dac))
        return f"dac differs first at sample {k}: kernel {int(a.dac[k])}, reference {int(b.dac[k])}"
    if not np.array_equal(a.resets, b.resets):
        k = int(np.argmax(np.any(a.resets != b.resets, axis=1)))
        return f"reset flags differ first at sample {k}"
    if a.states is not None and b.states is not None and not np.array_equal(a.states, b.states):
        bad = np.any(a.states != b.states, axis=1)
        k = int(np.argmax(bad))
        names = [n for j, n in enumerate(a.state_names) if a.states[k, j] != b.states[k, j]]
        return f"state registers differ first at sample {k}: {', '.join(names)}"
    oa = {k: v for k, v in a.overflow_events.items()}
    ob = {k: v for k, v in b.overflow_events.items()}
    if oa != ob:
        diff = {k: (oa.get(k), ob.get(k)) for k in set(oa) | set(ob) if oa.get(k) != ob.get(k)}
        return f"overflow event counts differ (kernel, reference): {diff}"
    return None


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, ResetfxError):
        return f"{type(exc).__name__}: {exc}"
    return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))[-4000:]


def _require_tools(targets: Sequence[str]) -> None:
    """A missing compiler or simulator is a setup problem (ToolError), not a finding."""
    if "c" in targets:
        from resetfx.verification.c_target import find_compiler
        find_compiler()
    if "verilog" in targets:
        from resetfx.verification.hdl_target import verilator_command
        verilator_command()


def _check_one(ir: ControllerIR, e: np.ndarray, res: FuzzResult, targets, wd: Path, reference_prefix: int,
               keep: bool) -> emulate.ControllerTrace | None:
    """Emulator, IR JSON round trip, reference interpreter and C for one IR; fills ``res``."""
    try:
        trace = emulate.run_controller(ir, e, record_states=True)
    except Exception as exc:  # the emulator must run every IR the builder made
        res.status, res.reason = "error", f"emulator: {_error_text(exc)}"
        return None
    res.overflow_events = {k: v for k, v in trace.overflow_events.items() if v}
    res.n_resets = int(trace.resets.sum())
    try:  # the reproducer stores the IR as JSON: the round trip must be lossless
        if ir_load.from_json(irmod.to_json(ir)) != ir:
            res.status = "mismatch"
            res.failures["ir_json"] = "the IR changes in a JSON round trip (ir.to_json / ir.from_json)"
    except Exception as exc:
        res.status = "error"
        res.failures["ir_json"] = f"IR JSON round trip raised: {_error_text(exc)}"
    if reference_prefix:
        k = min(int(e.shape[0]), int(reference_prefix))
        try:
            ref = emulate.reference_run(ir, e[:k], record_states=True)
            ker = emulate.run_controller(ir, e[:k], record_states=True)
            diff = _compare_traces(ker, ref)
            if diff is None and not (np.array_equal(ker.dac, trace.dac[:k])
                                     and np.array_equal(ker.states, trace.states[:k])):
                diff = "a prefix run differs from the same samples of the whole run"
        except Exception as exc:
            diff = f"reference interpreter raised: {_error_text(exc)}"
        if diff is None:
            res.samples_compared["reference"] = k
        else:
            res.status = "mismatch"
            res.failures["reference"] = diff
    if "c" in targets:
        from resetfx.verification.c_target import build_c, verify_build
        try:
            # the folder name never comes from unvalidated text, whatever built this IR
            cdir = wd / f"c_{_dir_token(ir.name)}_{_safe_digest(ir)}"
            build = build_c(ir, cdir)
            cres = verify_build(build, e, trace)
            if cres.ok:
                res.samples_compared["c"] = cres.n_samples
                if not keep:
                    shutil.rmtree(cdir, ignore_errors=True)
            else:
                res.status = "mismatch"
                res.failures["c"] = cres.describe()
        except Exception as exc:  # compile error, crash, sanitizer report, codegen refusing the IR
            res.status = "error" if res.status != "mismatch" else res.status
            res.failures["c"] = _error_text(exc)
    return trace


def _dir_token(name) -> str:
    """``name`` reduced to ``[A-Za-z0-9_]``, at most 48 characters (a folder name component)."""
    token = "".join(c if c.isascii() and (c.isalnum() or c == "_") else "_" for c in str(name))[:48]
    return token or "ir"


def _safe_digest(ir: ControllerIR) -> str:
    try:
        return ir.digest()
    except Exception:  # reported by the JSON round-trip check
        return f"nodigest{id(ir):x}"


def check_irs(cases: Sequence[tuple[ControllerIR, np.ndarray]], targets: Sequence[str] = ("c",),
              workdir: str | Path | None = None, reference_prefix: int = REFERENCE_PREFIX,
              keep: bool = False) -> list[FuzzResult]:
    """Check already-built IRs on their input vectors against every target (one Verilator build
    for all of them).  ``keep`` keeps the C build folders of designs that passed."""
    targets = tuple(targets)
    for t in targets:
        if t not in TARGETS:
            raise SpecError("fuzz.targets", f"unknown target {t!r}", ", ".join(TARGETS))
    if workdir is None:
        with tempfile.TemporaryDirectory(prefix="resetfx_fuzz_") as tmp:
            return check_irs(cases, targets, tmp, reference_prefix, keep)
    _require_tools(targets)
    wd = Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    results: list[FuzzResult] = []
    traces: list[emulate.ControllerTrace | None] = []
    for ir, vec in cases:
        t0 = time.perf_counter()
        e = np.asarray(vec, dtype=np.int64)
        res = FuzzResult(None, "equal", n_samples=int(e.shape[0]), ir=ir, vector=e)
        try:
            trace = _check_one(ir, e, res, targets, wd, reference_prefix, keep)
        except Exception as exc:  # nothing about one design may stop the run: it is a finding
            res.status = "error"
            res.reason = f"check crashed: {_error_text(exc)}"
            trace = None
        res.seconds = time.perf_counter() - t0
        results.append(res)
        traces.append(trace)
    if "verilog" in targets:
        live = [i for i, tr in enumerate(traces) if tr is not None]
        if live:
            t0 = time.perf_counter()
            from resetfx.verification.hdl_target import verify_verilog_many
            try:
                hres = verify_verilog_many([(cases[i][0], results[i].vector) for i in live], wd / "hdl")
            except Exception as exc:
                msg = _error_text(exc)
                for i in live:
                    results[i].status = "error" if results[i].status != "mismatch" else "mismatch"
                    results[i].failures["verilog"] = f"shared Verilator build/run of {len(live)} designs: {msg}"
                hres = None
            if hres is not None:
                build_dirs = set()
                for i, h in zip(live, hres):
                    if h.ok:
                        results[i].samples_compared["verilog"] = h.n_samples
                    else:
                        results[i].status = "mismatch"
                        results[i].failures["verilog"] = h.describe()
                    build_dirs.add(h.build_dir)
                if not keep and all(r.ok for r in results):
                    for d in build_dirs:
                        if d:
                            shutil.rmtree(d, ignore_errors=True)
            dt = (time.perf_counter() - t0) / len(live)
            for i in live:
                results[i].seconds += dt
    return results


def check_designs(designs: Sequence[FuzzDesign], n_samples: int = 20_000, targets: Sequence[str] = ("c",),
                  workdir: str | Path | None = None, reference_prefix: int = REFERENCE_PREFIX,
                  keep: bool = False) -> list[FuzzResult]:
    """Build and check several designs; the Verilog target shares one Verilator build for all."""
    built: list[tuple[int, ControllerIR, np.ndarray]] = []
    narrowed: dict[int, QFormat | None] = {}
    results: list[FuzzResult | None] = [None] * len(designs)
    for i, d in enumerate(designs):
        t0 = time.perf_counter()
        try:
            ir, narrowed[i] = d.build()
        except (SpecError, FormatError) as exc:
            results[i] = FuzzResult(d, "rejected", reason=f"{type(exc).__name__}: {exc}",
                                    seconds=time.perf_counter() - t0)
            continue
        except Exception as exc:  # the builder must refuse cleanly, never crash
            results[i] = FuzzResult(d, "error", reason=f"IR builder crashed: {_error_text(exc)}",
                                    seconds=time.perf_counter() - t0)
            continue
        built.append((i, ir, d.inputs(n_samples)))
    checked = check_irs([(ir, v) for _, ir, v in built], targets, workdir, reference_prefix, keep) if built else []
    for (i, _, _), r in zip(built, checked):
        r.design = designs[i]
        r.narrow_format = narrowed.get(i)
        results[i] = r
    return results  # type: ignore[return-value]


def check_design(design: FuzzDesign, n_samples: int = 20_000, targets: Sequence[str] = ("c",),
                 workdir: str | Path | None = None, reference_prefix: int = REFERENCE_PREFIX,
                 keep: bool = False) -> FuzzResult:
    """Emulator vs C (vs Verilog when ``"verilog"`` is in ``targets``), bit for bit on every sample
    and every persisting register, plus numba kernel vs reference interpreter on a prefix."""
    return check_designs([design], n_samples, targets, workdir, reference_prefix, keep)[0]


# ---------------------------------------------------------------------------------------------
# Reproducers
# ---------------------------------------------------------------------------------------------

def reproducer(result: FuzzResult, seed: int | None = None, index: int | None = None,
               targets: Sequence[str] = ("c",)) -> dict:
    """The JSON-able record of a failing design: IR JSON, input vector, design and seed."""
    d = {
        "format": REPRODUCER_FORMAT, "version": REPRODUCER_VERSION, "seed": seed, "index": index,
        "status": result.status, "reason": result.reason, "targets": list(targets),
        "failures": dict(result.failures), "design": result.design.to_dict() if result.design else None,
        "design_text": result.design.describe() if result.design else "",
        "ir_digest": None, "ir": None,
        "n_samples": result.n_samples,
        "input": [int(v) for v in result.vector] if result.vector is not None else None,
    }
    if result.ir is not None:
        try:
            d["ir"] = json.loads(irmod.to_json(result.ir))
            d["ir_digest"] = result.ir.digest()
        except Exception as exc:  # the failure may be the JSON itself; the design still rebuilds it
            d["ir_error"] = _error_text(exc)
    return d


def load_reproducer(path: str | Path) -> dict:
    """The reproducer at ``path``, every part validated before anything runs (see
    :mod:`resetfx.verification.fuzz_load`): ``ir``, ``design`` and ``input`` come back as a ControllerIR, a
    FuzzDesign and an int64 array (or None)."""
    from resetfx.verification.fuzz_load import load_reproducer as load
    return load(path)


def replay(path: str | Path, targets: Sequence[str] | None = None, workdir=None) -> FuzzResult:
    """Re-check a stored reproducer: its IR on its input (the design is rebuilt only when the
    reproducer has no IR, i.e. the builder itself failed).  The whole file is validated first:
    a bad reproducer raises SpecError before any folder is made or any compiler runs."""
    d = load_reproducer(path)
    targets = tuple(targets) if targets is not None else d["targets"]
    design = d["design"]
    if d["ir"] is None:
        return check_design(design, d["n_samples"] or 20_000, targets, workdir)
    res = check_irs([(d["ir"], d["input"])], targets, workdir)[0]
    res.design = design
    return res


# ---------------------------------------------------------------------------------------------
# The long run
# ---------------------------------------------------------------------------------------------

@dataclass
class FuzzSummary:
    seed: int
    targets: tuple[str, ...]
    n_samples: int
    designs: int = 0
    rejected: int = 0
    checked: int = 0
    failed: int = 0
    samples_compared: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    reproducers: list[str] = field(default_factory=list)
    rejected_reasons: dict[str, int] = field(default_factory=dict)

    @property
    def designs_per_s(self) -> float:
        return self.designs / self.seconds if self.seconds > 0 else 0.0

    def line(self) -> str:
        comp = ", ".join(f"{k} {v:.3g}" for k, v in self.samples_compared.items()) or "none"
        return (f"fuzz seed {self.seed}: {self.designs} designs ({self.rejected} rejected, {self.checked} checked), "
                f"{self.designs_per_s:.2f} designs/s, samples compared: {comp}; {self.failed} failing")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["targets"] = list(self.targets)
        d["designs_per_s"] = round(self.designs_per_s, 4)
        d["seconds"] = round(self.seconds, 3)
        return d


def _reason_key(reason: str) -> str:
    head = reason.split(":", 2)
    return ":".join(head[:2])[:80] if len(head) > 1 else reason[:80]


def run_fuzz(minutes: float | None, seed: int, outdir: str | Path, targets: Sequence[str] = ("c",), *,
             n_samples: int = 20_000, max_designs: int | None = None, batch: int | None = None,
             force: bool = False, quiet: bool = True, workdir: str | Path | None = None,
             log=None) -> FuzzSummary:
    """Check random designs ``(seed, 0), (seed, 1), ...`` for ``minutes`` (or ``max_designs``),
    storing every failing one as ``fail_<seed>_<index>.json`` in ``outdir`` and a summary in
    ``fuzz_summary.json``.  Design ``i`` is a deterministic function of ``(seed, i)``.  The run
    stops at whichever limit comes first; ``minutes=None`` means no time limit (then
    ``max_designs`` is required).  At least one batch of designs is always checked."""
    from resetfx.reports.outputs import OutputDir
    targets = tuple(targets)
    for t in targets:
        if t not in TARGETS:
            raise SpecError("fuzz.targets", f"unknown target {t!r}", ", ".join(TARGETS))
    if minutes is None:
        if max_designs is None:
            raise SpecError("fuzz.minutes", "a run without a time limit needs a design count", "minutes or designs")
    elif isinstance(minutes, bool) or not (isinstance(minutes, (int, float)) and math.isfinite(minutes) and minutes >= 0):
        raise SpecError("fuzz.minutes", f"must be a non-negative number, got {minutes!r}", ">= 0")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError("fuzz.seed", f"must be a non-negative integer, got {seed!r}", ">= 0")
    if not isinstance(n_samples, int):
        raise SpecError("fuzz.samples", f"must be a positive integer, got {n_samples!r}", f"1 .. {budget.MAX_FUZZ_SAMPLES}")
    budget.check_count("fuzz.samples", n_samples, budget.MAX_FUZZ_SAMPLES)
    if max_designs is not None and (not isinstance(max_designs, int) or max_designs < 1):
        raise SpecError("fuzz.designs", f"must be a positive integer, got {max_designs!r}", ">= 1")
    _require_tools(targets)
    out = OutputDir(outdir, force)
    say = log or ((lambda s: None) if quiet else (lambda s: print(s, flush=True)))
    batch = batch or (8 if "verilog" in targets else 1)
    summ = FuzzSummary(seed, targets, n_samples)
    t_start = time.monotonic()
    deadline = math.inf if minutes is None else t_start + 60.0 * minutes
    last_report = t_start
    index = 0
    own_tmp = None
    if workdir is None:
        own_tmp = tempfile.TemporaryDirectory(prefix="resetfx_fuzz_")
        workdir = own_tmp.name
    try:
        while True:
            if max_designs is not None and index >= max_designs:
                break
            if index > 0 and time.monotonic() >= deadline:
                break
            n = batch if max_designs is None else min(batch, max_designs - index)
            designs = [random_design(np.random.default_rng([seed, index + j]), name=f"fz{index + j}") for j in range(n)]
            results = check_designs(designs, n_samples, targets, workdir)
            for j, r in enumerate(results):
                summ.designs += 1
                if r.status == "rejected":
                    summ.rejected += 1
                    key = _reason_key(r.reason)
                    summ.rejected_reasons[key] = summ.rejected_reasons.get(key, 0) + 1
                    continue
                summ.checked += 1
                for k, v in r.samples_compared.items():
                    summ.samples_compared[k] = summ.samples_compared.get(k, 0) + v
                if r.failed:
                    summ.failed += 1
                    fname = f"fail_{seed}_{index + j}.json"
                    out.write_text(fname, json.dumps(reproducer(r, seed, index + j, targets), indent=1,
                                                     sort_keys=True) + "\n")
                    summ.reproducers.append(fname)
                    say(f"FAILING design {index + j} -> {out.path / fname}\n{r.describe()}")
            index += n
            now = time.monotonic()
            summ.seconds = now - t_start
            if now - last_report >= 10.0:
                last_report = now
                say(summ.line())
                out.write_text("fuzz_summary.json", json.dumps(summ.to_dict(), indent=1, sort_keys=True) + "\n")
    finally:
        summ.seconds = time.monotonic() - t_start
        if own_tmp is not None:
            own_tmp.cleanup()
        out.write_text("fuzz_summary.json", json.dumps(summ.to_dict(), indent=1, sort_keys=True) + "\n")
    return summ


# ---------------------------------------------------------------------------------------------
# CLI:  resetfx fuzz --minutes N --seed S -o DIR [--verilog]
# ---------------------------------------------------------------------------------------------

def setup_cli(p: argparse.ArgumentParser) -> None:
    """Arguments of ``resetfx fuzz``; ``func`` returns 0 when every design was bit-exact, 1 when a
    mismatch (or a target error) was found."""
    p.add_argument("--minutes", type=budget.count_arg, default=None,
                   help=f"how long to run, 0..{budget.MAX_FUZZ_MINUTES:g} (default 1, or no limit when --designs is given)")
    p.add_argument("--seed", type=int, default=0, help="design i is a function of (seed, i) (default 0)")
    p.add_argument("-o", "--out", default=None, help="folder for failing-design reproducers and fuzz_summary.json")
    p.add_argument("--verilog", action="store_true", help="also check the Verilog with Verilator (slower)")
    p.add_argument("--no-c", action="store_true", help="skip the C target (with --verilog: Verilog only)")
    p.add_argument("--samples", type=budget.count_arg, default=20_000,
                   help=f"input samples per design, 1..{budget.MAX_FUZZ_SAMPLES} (default 20000)")
    p.add_argument("--designs", type=int, default=None, help="stop after this many designs")
    p.add_argument("--replay", default=None, metavar="FILE", help="re-check one stored reproducer instead")
    p.add_argument("--force", action="store_true", help="write into a folder that holds other files")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_fuzz)


def cmd_fuzz(args) -> int:
    targets = tuple(t for t, on in (("c", not args.no_c), ("verilog", args.verilog)) if on)
    if not targets:
        raise SpecError("fuzz targets", "--no-c without --verilog leaves nothing to check", "C, Verilog or both")
    if args.replay:
        res = replay(args.replay, targets)
        print(res.describe())
        return 1 if res.failed else 0
    if not args.out:
        raise SpecError("fuzz -o/--out", "an output folder is required", "a new or resetfx-made folder")
    minutes = args.minutes if args.minutes is not None else (None if args.designs else 1.0)
    if minutes is not None and (isinstance(minutes, str) or not math.isfinite(minutes) or minutes < 0
                                or minutes > budget.MAX_FUZZ_MINUTES):
        raise SpecError("fuzz --minutes", f"must be a number of minutes in range, got {minutes!r}",
                        f"0 .. {budget.MAX_FUZZ_MINUTES:g} (a week)")
    if args.designs is not None and args.designs < 1:
        raise SpecError("fuzz --designs", f"must be a positive integer, got {args.designs}", ">= 1")
    # checked before any design is built: every design allocates this many samples several times
    n_samples = budget.check_count("fuzz --samples", args.samples, budget.MAX_FUZZ_SAMPLES)
    if args.seed < 0:
        raise SpecError("fuzz --seed", f"must be a non-negative integer, got {args.seed}", ">= 0")
    summ = run_fuzz(float(minutes) if minutes is not None else None, args.seed, args.out, targets,
                    n_samples=n_samples, max_designs=args.designs,
                    force=args.force, quiet=args.quiet)
    print(summ.line())
    if summ.failed:
        print(f"{summ.failed} failing design(s); reproducers in {args.out}/: {', '.join(summ.reproducers[:5])}"
              f"{' ...' if len(summ.reproducers) > 5 else ''}  (re-check with: resetfx fuzz --replay FILE)",
              file=sys.stderr)
        return 1
    return 0
