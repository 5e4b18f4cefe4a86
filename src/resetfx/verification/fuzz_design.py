"""Fuzz designs: the description of a random controller and the generator that draws one.

Owns *what a fuzz design is*, as plain frozen data with a lossless JSON form
(:class:`BlockSpec`, :class:`FuzzDesign`), how it becomes a model, an IR and an input, and how a
random but valid one is drawn (:func:`random_design`):

* a random ordering of 1-4 linear blocks (lead, pure lag, PI, low-pass, gain, the shaping filter used
  as a linear block, a second-order low-pass with real poles, a resonant ``lowpass2`` with damping
  down to 0.05, a ``notch``: complex poles and zeros) and 1-2 reset elements (FORE, Clegg or a
  second-order reset element SORE with complex poles; partial reset ``gamma`` in [-1, 1] with -1, 0
  and 1 drawn on purpose, with or without a shaping filter deciding the reset instants);
* corner frequencies drawn log-uniformly in 0.1-5 kHz at ``fs = 20 kHz`` (every corner below fs/2;
  Clegg integrators and lags have an integrator pole, which the range analysis clamps);
* a random word-length policy (signals and states 16-48 bits, coefficients so that products stay
  within 64 bits), every rounding and overflow mode, random input/DAC widths, headroom, Zeno guard
  and discretisation method;
* optionally one register forced to a deliberately too-narrow format (``narrow``) so that the
  saturate and wrap paths really run;
* a random input family of :mod:`resetfx.verification.inputs`;
* with probability ``plant_prob``, a plant to close the loop around (:mod:`resetfx.verification.fuzz_plant`:
  integrators, free and damped masses, a mass with a lightly damped mode, input delays).

Blocks are made by the model's own factories (:func:`resetfx.model.block_factories.block_from_params`, the
factories a spec's blocks use too), never by code of the fuzzer.  The generator draws through a
tiny :class:`Source` interface, so the same code serves a ``numpy.random.Generator``
(:class:`RngSource`, the CLI run) and Hypothesis (:class:`DrawSource`, :func:`design_strategy`;
Hypothesis is imported only there, it is not a runtime dependency).  Design ``i`` of a campaign is
a deterministic function of ``(seed, i)``: the draws, their order and the JSON are part of the
determinism fingerprint (tests/flow/test_determinism.py).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Sequence

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.emulation import emulate
from resetfx.fixedpoint.arithmetic import Overflow, QFormat, Rounding, int_bits_for
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.model import blocks
from resetfx.model import block_factories
from resetfx.model.controller import Controller
from resetfx.model.discretise import discretise
from resetfx.verification.fuzz_plant import PlantDraw, random_plant
from resetfx.verification.inputs import INPUT_KINDS, make_input

FS_HZ = 20_000.0
#: Corner frequencies are drawn log-uniformly in this band (Hz); all are below fs/2.
F_LO_HZ, F_HI_HZ = 100.0, 5_000.0
LINEAR_KINDS = ("lead", "lag", "pi", "lowpass", "gain", "shaping", "tf2", "lowpass2", "notch")
RESET_KINDS = ("fore", "clegg", "sore")
SHAPING_KINDS = ("shaping", "lowpass", "lead")
#: Parameters of each block kind, in order: those of its model factory (what :meth:`BlockSpec.build` passes).
BLOCK_PARAMS = {kind: block_factories.BLOCK_FACTORIES[kind][1] for kind in LINEAR_KINDS + RESET_KINDS}
#: Samples of a design's input on which the peak of a ``narrow`` register is measured.
NARROW_PROBE_SAMPLES = 20_000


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
        """The parameter ``key``."""
        return dict(self.params)[key]

    def build(self) -> blocks.Block:
        """The model block, made by the kind's factory in :data:`resetfx.model.block_factories.BLOCK_FACTORIES`."""
        shp = self.shaping.build() if self.shaping is not None else None
        if self.kind not in BLOCK_PARAMS:
            raise SpecError(f"fuzz.blocks.{self.name}.kind", f"unknown kind {self.kind!r}",
                            ", ".join(LINEAR_KINDS + RESET_KINDS))
        # a linear block has no shaping filter: the loader refuses one, a hand-made spec's is ignored
        return block_factories.block_from_params(self.kind, self.name, dict(self.params), shp if self.is_reset else None)

    def to_dict(self) -> dict:
        """JSON-able form; numbers as ``float.hex`` text, so the round trip is exact."""
        d = {"kind": self.kind, "name": self.name, "params": [[k, float(v).hex()] for k, v in self.params]}
        if self.shaping is not None:
            d["shaping"] = self.shaping.to_dict()
        return d

    @staticmethod
    def from_dict(d: dict) -> "BlockSpec":
        """The inverse of :meth:`to_dict` for trusted data (a file goes through
        :func:`resetfx.verification.fuzz_load.design_from_dict`)."""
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
    plant: PlantDraw | None = None

    # -- the pipeline ------------------------------------------------------------------------
    def controller(self) -> Controller:
        """The continuous-time controller: the blocks in order."""
        return Controller(self.name, tuple(b.build() for b in self.blocks))

    def discrete(self):
        """The controller discretised at ``fs_hz`` with ``method``."""
        return discretise(self.controller(), self.fs_hz, self.method)

    def policy(self, overrides: tuple = ()):
        """The word-length policy of this design, with ``overrides`` (register, format) allowed to wrap."""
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
        if self.narrow[0] not in {r.name for r in ir.registers}:
            raise SpecError("fuzz.narrow", f"register {self.narrow[0]!r} does not exist", "a signal or state register")
        fmt = self.narrow_format(ir)
        if fmt is None:
            return ir, None
        return build_ir(dc, self.policy(((self.narrow[0], fmt),))), fmt

    def build_ir(self) -> ControllerIR:
        """The IR of :meth:`build` alone."""
        return self.build()[0]

    def inputs(self, n_samples: int) -> np.ndarray:
        """The first ``n_samples`` of this design's input family (:func:`resetfx.verification.inputs.make_input`)."""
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
        """JSON-able form; floats as ``float.hex`` text, so the round trip is exact."""
        d = {k: v for k, v in asdict(self).items() if k not in ("blocks", "plant")}
        d["blocks"] = [b.to_dict() for b in self.blocks]
        d["plant"] = self.plant.to_dict() if self.plant is not None else None
        d["fs_hz"] = float(self.fs_hz).hex()
        d["integrator_headroom"] = float(self.integrator_headroom).hex()
        d["narrow"] = list(self.narrow) if self.narrow is not None else None
        return d

    @staticmethod
    def from_dict(d: dict) -> "FuzzDesign":
        """The inverse of :meth:`to_dict` for trusted data (a file goes through
        :func:`resetfx.verification.fuzz_load.design_from_dict`)."""
        kw = dict(d)
        kw["blocks"] = tuple(BlockSpec.from_dict(b) for b in d["blocks"])
        kw["fs_hz"] = float.fromhex(d["fs_hz"])
        kw["integrator_headroom"] = float.fromhex(d["integrator_headroom"])
        kw["narrow"] = tuple(d["narrow"]) if d.get("narrow") is not None else None
        kw["plant"] = PlantDraw.from_dict(d["plant"]) if d.get("plant") is not None else None
        return FuzzDesign(**kw)

    def describe(self) -> str:
        """One line: the blocks with their parameters, the policy and the input."""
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
                f"zeno {self.zeno_guard}{narrow}; input {self.input_kind} seed {self.input_seed}"
                + (f"; closed loop with {self.plant.describe()}" if self.plant is not None else ""))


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
        # real distinct poles (zeta > 1): 1x1 modal blocks
        return BlockSpec(kind, name, (("wn_hz", _freq(src, F_LO_HZ, 2_000.0)), ("zeta", src.real(1.1, 2.5)),
                                      ("k", _signed(src, -0.5, 0.5))))
    if kind == "lowpass2":
        # complex poles down to a lightly damped 0.05 (2x2 rotation blocks of the modal form)
        return BlockSpec(kind, name, (("freq_hz", _freq(src, F_LO_HZ, 4_000.0)), ("damping", src.log_real(0.05, 1.5))))
    if kind == "notch":
        zp = src.log_real(0.05, 1.0)
        return BlockSpec(kind, name, (("freq_hz", _freq(src, F_LO_HZ, 4_000.0)), ("zero_damping", zp * src.real(0.0, 0.7)),
                                      ("pole_damping", zp)))
    raise SpecError("fuzz.blocks.kind", f"unknown linear kind {kind!r}", ", ".join(LINEAR_KINDS))


def _reset_block(src: Source, kind: str, name: str) -> BlockSpec:
    shaping = None
    if src.boolean(0.5):
        shaping = _linear_block(src, src.choice(SHAPING_KINDS), f"{name}_shaping")
    if kind == "fore":
        return BlockSpec(kind, name, (("wr_hz", _freq(src)), ("gamma", _gamma(src))), shaping)
    if kind == "sore":
        # a second-order reset element: complex poles (zeta < 1) reset together by one gamma
        return BlockSpec(kind, name, (("wn_hz", _freq(src, F_LO_HZ, 4_000.0)), ("zeta", src.log_real(0.1, 1.5)),
                                      ("gamma", _gamma(src))), shaping)
    return BlockSpec(kind, name, (("gamma", _gamma(src)), ("ki", 2 * math.pi * _freq(src))), shaping)


def random_design(src: Source | np.random.Generator | int, name: str = "fz0", *, narrow_prob: float = 0.25,
                  force_narrow: str | None = None, input_kind: str | None = None, method: str | None = None,
                  fs_hz: float = FS_HZ, plant_prob: float = 0.5) -> FuzzDesign:
    """A random valid design (see the module docstring).

    Parameters
    ----------
    src : Source, numpy.random.Generator or int
        What to draw with; a generator or a seed is wrapped in a :class:`RngSource`.
    name : str
        The design's name (the IR and C prefix).
    narrow_prob : float
        Probability that one register is narrowed (when ``force_narrow`` is None).
    force_narrow : {"state", "signal", "any"} or None
        Always narrow a register of that kind (overflow tests).
    input_kind, method : str or None
        Fix the input family and the discretisation method instead of drawing them.
    fs_hz : float
        Sampling rate.
    plant_prob : float
        Probability that the design is also closed around a drawn plant
        (:mod:`resetfx.verification.fuzz_plant`).

    Returns
    -------
    FuzzDesign
        The same design for the same draws.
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
    if plant_prob > 0 and src.boolean(plant_prob):
        design = replace(design, plant=random_plant(src))
    return design


def design_strategy(**kwargs):
    """Hypothesis strategy of :class:`FuzzDesign`.

    Parameters
    ----------
    **kwargs
        As for :func:`random_design` (all but ``src``).

    Returns
    -------
    hypothesis.strategies.SearchStrategy
        Designs drawn through a :class:`DrawSource`, so failing ones shrink.
    """
    from hypothesis import strategies as st

    @st.composite
    def designs(draw):
        return random_design(DrawSource(draw), **kwargs)

    return designs()
