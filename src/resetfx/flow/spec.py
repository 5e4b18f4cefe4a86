"""The design spec: TOML in, a validated :class:`Spec` out (or one clear error naming the field).

Owns the spec format (documented in ``docs/spec.md`` and ``examples/``), its validation (unknown
keys are errors with the nearest valid key suggested; types and ranges are checked and reported
with the dotted field name and the allowed values), and the embedded default: the paper's PI+CgLp
in sequence 1 on the paper's stage.

Everything downstream receives frozen dataclasses, never the raw dict.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from resetfx.model import blocks as model
from resetfx.core import budget as _budget
from resetfx.core.errors import SpecError, SpecTypeError
from resetfx.core.identifiers import check_identifier
from resetfx.fixedpoint.arithmetic import parse_overflow, parse_rounding
from resetfx.fixedpoint.quantise import POLICIES, WordLengthPolicy
from resetfx.model.hardware import NI9263_RAW_SPAN_V
from resetfx.core.spec_values import (boolean as _bool, freq as _freq, key_path, matrix, num as _num, num_list
                                      as _num_list, read_toml, string as _str, table_of as _table,
                                      unknown_keys as _unknown_keys, vector)

# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------



# ---------------------------------------------------------------------------------------------
# The spec
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlantConfig:
    """Plant P(s) and the units it is written in (see docs/units.md)."""

    num: tuple[float, ...] = (1.0,)
    den: tuple[float, ...] = model.PAPER_PLANT_DEN
    input_unit: str = "dac_code"
    output_unit: str = "counts"

    def ss(self) -> model.StateSpace:
        return model.StateSpace.from_tf(list(self.num), list(self.den), "plant")


@dataclass(frozen=True)
class LoopSection:
    """The spec's loop, sensor and actuator sections (the emulator's loop is built from them by
    :func:`resetfx.flow.loop_setup.loop_config_from_spec`)."""

    clock_hz: float = 40e6
    rate_hz: float = 20_000.0
    latency_budget_cycles: int | None = None
    encoder_resolution_m: float = 100e-9
    encoder_quantiser: str = "floor"
    dac_bits: int = 16
    dac_range_v: float = 10.0
    dac_lsb: str = "ideal"          # "ideal" = 2*range/2^bits, "ni9263" = the NI 9263's raw span / 2^bits

    @property
    def ticks_per_period(self) -> int:
        return int(round(self.clock_hz / self.rate_hz))

    @property
    def dac_lsb_v(self) -> float:
        if self.dac_lsb == "ni9263":
            return NI9263_RAW_SPAN_V / 2 ** self.dac_bits
        return 2 * self.dac_range_v / 2 ** self.dac_bits


@dataclass(frozen=True)
class FixedPointConfig:
    policy: WordLengthPolicy = POLICIES["default"]
    auto: bool = True                 # choose the word length from the error budget
    error_budget_counts: float = 1.0


@dataclass(frozen=True)
class ExperimentConfig:
    reproduce: bool = False
    sensitivity_sweep: bool = False
    step_response: bool = True
    float_vs_fixed: bool = True
    verify_samples_c: int = 1_000_000
    verify_samples_verilog: int = 100_000
    verilog: bool = True


@dataclass(frozen=True)
class Spec:
    name: str
    controller: model.Controller
    design: model.PiCgLpDesign | None
    sequence: tuple[str, ...]
    shaping: bool
    plant: PlantConfig
    method: str
    prewarp_hz: float | None
    loop: LoopSection
    fixed_point: FixedPointConfig
    experiments: ExperimentConfig
    kp_auto: bool
    source: str = "<embedded default: the paper's PI+CgLp, sequence 1>"

    @property
    def units_gain(self) -> float:
        """Factor from the plant's units to the controller IR's counts -> DAC codes.

        The controller is designed for P(s) in ``plant.input_unit`` per ``plant.output_unit``; the
        FPGA computes DAC codes from encoder counts, so its gain is C times
        (codes per plant input unit) x (plant output units per encoder count)."""
        return _codes_per_input_unit(self.plant.input_unit, self.loop) * _output_units_per_count(self.plant.output_unit, self.loop)


INPUT_UNITS = ("dac_code", "V")
OUTPUT_UNITS = ("counts", "m", "mm", "um")


def _codes_per_input_unit(unit: str, loop: LoopSection) -> float:
    return 1.0 if unit == "dac_code" else 1.0 / loop.dac_lsb_v


def _output_units_per_count(unit: str, loop: LoopSection) -> float:
    scale = {"counts": None, "m": 1.0, "mm": 1e3, "um": 1e6}[unit]
    return 1.0 if scale is None else loop.encoder_resolution_m * scale


TOP_KEYS = {"name", "controller", "plant", "discretisation", "loop", "sensor", "actuator", "fixed_point", "experiments"}
PICGLP_KEYS = {"type", "sequence", "shaping", "wc_hz", "wd_hz", "wt_hz", "wr_hz", "wi_hz", "gamma", "kp", "alpha",
               "wf_hz", "a"}
CUSTOM_KEYS = {"type", "sequence", "blocks"}
BLOCK_KINDS = {
    "lead": {"kind", "wd_hz", "wt_hz"},
    "pi": {"kind", "kp", "wi_hz"},
    "lag": {"kind", "wi_hz"},
    "lowpass": {"kind", "wf_hz"},
    "gain": {"kind", "k"},
    "shaping": {"kind", "wc_hz", "wf_hz", "a"},
    "tf": {"kind", "num", "den"},
    "fore": {"kind", "wr_hz", "gamma", "shaping"},
    "clegg": {"kind", "gamma", "shaping", "ki"},
    "reset": {"kind", "A", "B", "C", "D", "gamma", "shaping"},
}


def default_spec() -> Spec:
    return parse_spec({}, source="<embedded default: the paper's PI+CgLp, sequence 1>")


def load_spec(path: str | Path | None) -> Spec:
    if path is None:
        return default_spec()
    data, source = read_toml(path)
    return parse_spec(data, source=source)


def parse_spec(data: dict, source: str = "<dict>") -> Spec:
    _unknown_keys(data, TOP_KEYS, "")
    ct0 = data.get("controller", {}) if isinstance(data.get("controller", {}), dict) else {}
    default_name = "resetfx_ctrl"
    if ct0.get("type", "pi_cglp") == "pi_cglp":
        try:
            n = model.sequence_number(model.parse_sequence(ct0.get("sequence", 1)))
        except SpecError:
            n = None
        default_name = f"picglp_seq{n}" if n else "picglp"
        if ct0.get("shaping") is True:
            default_name += "_shaping"
    name = check_identifier(data.get("name", default_name), "name")

    # --- plant (needed to tune Kp) ---
    pt = _table(data, "plant")
    _unknown_keys(pt, {"num", "den", "input_unit", "output_unit"}, "plant")
    plant = PlantConfig(
        tuple(_num_list(pt["num"], "plant.num")) if "num" in pt else PlantConfig.num,
        tuple(_num_list(pt["den"], "plant.den")) if "den" in pt else PlantConfig.den,
        _str(pt, "input_unit", "plant", "dac_code", INPUT_UNITS),
        _str(pt, "output_unit", "plant", "counts", OUTPUT_UNITS),
    )
    plant_ss = plant.ss()
    if any(p.real >= 0 for p in plant_ss.poles()):
        # the paper's stage is stable; the range analysis/experiments assume it
        raise SpecError("plant.den", "the plant has a pole in the closed right half plane", "a stable plant")

    # --- controller ---
    ct = _table(data, "controller")
    ctype = _str(ct, "type", "controller", "pi_cglp", ("pi_cglp", "custom"))
    design = None
    kp_auto = False
    if ctype == "pi_cglp":
        design, controller, shaping, kp_auto = _picglp(ct, plant_ss, name)
    else:
        _unknown_keys(ct, CUSTOM_KEYS, "controller")
        blocks_t = _table(ct, "blocks", "controller")
        if not blocks_t:
            raise SpecError("controller.blocks", "a custom controller needs blocks", "one table per block")
        parts: dict[str, model.Block] = {}
        shaping_refs = {}
        for bname, bt in blocks_t.items():
            where = key_path("controller.blocks", bname)
            check_identifier(bname, where)
            if not isinstance(bt, dict):
                raise SpecTypeError(where, "a table", bt)
            kind = _str(bt, "kind", where, None, tuple(BLOCK_KINDS))
            _unknown_keys(bt, BLOCK_KINDS[kind], where)
            try:
                parts[bname] = _block(kind, bname, bt, where)
            except SpecError as exc:
                if exc.field == bname or exc.field.startswith(bname + "."):
                    raise SpecError(f"controller.blocks.{exc.field}", exc.message, exc.allowed) from None
                raise
            if "shaping" in bt:
                shaping_refs[bname] = _str(bt, "shaping", where)
        for bname, sref in shaping_refs.items():
            shp = parts.get(sref)
            if shp is None or shp.is_reset:
                raise SpecError(f"controller.blocks.{bname}.shaping", f"{sref!r} is not a linear block of this spec",
                                ", ".join(n for n, b in parts.items() if not b.is_reset) or "no linear blocks")
            parts[bname] = parts[bname].with_shaping(replace(shp, name=f"{bname}_shaping"))
        if "sequence" not in ct:
            raise SpecError("controller.sequence", "is required for a custom controller", "a list of block names")
        seq = model.parse_sequence(ct["sequence"])
        controller = model.build_controller(parts, seq, name=name)
        shaping = any(b.is_reset and b.shaping is not None for b in controller.blocks)

    # --- discretisation ---
    dt = _table(data, "discretisation")
    _unknown_keys(dt, {"method", "prewarp_hz"}, "discretisation")
    from resetfx.model.discretise import parse_method
    method = parse_method(_str(dt, "method", "discretisation", "tustin"), "discretisation.method")
    prewarp = dt.get("prewarp_hz")
    if prewarp is not None:
        prewarp = float(_num(dt, "prewarp_hz", "discretisation", positive=True))

    # --- loop, sensor, actuator ---
    lt = _table(data, "loop")
    _unknown_keys(lt, {"clock_hz", "rate_hz", "latency_budget_cycles"}, "loop")
    st = _table(data, "sensor")
    _unknown_keys(st, {"resolution_m", "quantiser"}, "sensor")
    at = _table(data, "actuator")
    _unknown_keys(at, {"dac_bits", "range_v", "lsb"}, "actuator")
    clock = float(_num(lt, "clock_hz", "loop", 40e6, lo=1e3, hi=1e10))
    # the clock must give at least 4 ticks per period; the rate cap bounds every run sized in
    # seconds of loop time (word-length search, step responses, sweeps): see resetfx.core.budget
    rate = float(_num(lt, "rate_hz", "loop", 20_000.0, lo=1.0, hi=min(clock / 4, _budget.MAX_RATE_HZ)))
    ticks = clock / rate
    if abs(ticks - round(ticks)) > 1e-9 * ticks:
        raise SpecError("loop.rate_hz", f"clock {clock:g} Hz / rate {rate:g} Hz = {ticks:g} is not a whole number of ticks",
                        "a rate that divides the clock")
    lat_budget = lt.get("latency_budget_cycles")
    if lat_budget is not None:
        lat_budget = int(_num(lt, "latency_budget_cycles", "loop", integer=True, lo=1, hi=int(round(ticks)) - 1))
    loop = LoopSection(
        clock, rate, lat_budget,
        float(_num(st, "resolution_m", "sensor", 100e-9, lo=1e-12, hi=1e-2)),
        _str(st, "quantiser", "sensor", "floor", ("floor", "round")),
        int(_num(at, "dac_bits", "actuator", 16, integer=True, lo=4, hi=24)),
        float(_num(at, "range_v", "actuator", 10.0, lo=1e-3, hi=1e3)),
        _str(at, "lsb", "actuator", "ideal", ("ideal", "ni9263")),
    )

    # --- fixed point ---
    ft = _table(data, "fixed_point")
    _unknown_keys(ft, {"policy", "signal_bits", "state_bits", "coef_bits", "rounding", "overflow", "input_bits",
                       "error_budget_counts", "integrator_headroom", "zeno_guard", "overrides"}, "fixed_point")
    pol_name = _str(ft, "policy", "fixed_point", "auto", ("auto",) + tuple(POLICIES))
    base = POLICIES["default"] if pol_name == "auto" else POLICIES[pol_name]
    kw = {}
    for k in ("signal_bits", "state_bits", "coef_bits"):
        if k in ft:
            kw[k] = int(_num(ft, k, "fixed_point", integer=True, lo=4, hi=48))
    if "input_bits" in ft:
        kw["input_bits"] = int(_num(ft, "input_bits", "fixed_point", integer=True, lo=2, hi=32))
    if "integrator_headroom" in ft:
        kw["integrator_headroom"] = float(_num(ft, "integrator_headroom", "fixed_point", lo=1, hi=1e6))
    if "rounding" in ft:
        kw["rounding"] = parse_rounding(ft["rounding"], "fixed_point.rounding")
    if "overflow" in ft:
        kw["overflow"] = parse_overflow(ft["overflow"], "fixed_point.overflow")
    if "zeno_guard" in ft:
        kw["zeno_guard"] = _bool(ft, "zeno_guard", "fixed_point", True)
    kw["dac_bits"] = loop.dac_bits
    ot = _table(ft, "overrides", "fixed_point")
    overrides, wrap_ok = [], []
    for reg, fmt in ot.items():
        where = key_path("fixed_point.overrides", reg)
        check_identifier(reg, where)
        if not isinstance(fmt, dict):
            raise SpecTypeError(where, "a table {word_bits = W, frac_bits = F}", fmt)
        _unknown_keys(fmt, {"word_bits", "frac_bits", "wrap"}, where)
        from resetfx.fixedpoint.arithmetic import QFormat
        overrides.append((reg, QFormat(int(_num(fmt, "word_bits", where, integer=True, lo=2, hi=48)),
                                       int(_num(fmt, "frac_bits", where, integer=True, lo=-64, hi=96)))))
        if _bool(fmt, "wrap", where, False):
            # the user accepts that this register wraps when it exceeds its format (overflow = "wrap")
            wrap_ok.append(reg)
    if overrides:
        kw["overrides"] = tuple(overrides)
        kw["wrap_ok"] = tuple(wrap_ok)
    policy = replace(base, **kw)
    auto = pol_name == "auto" and not any(k in ft for k in ("signal_bits", "state_bits", "coef_bits", "overrides"))
    budget = float(_num(ft, "error_budget_counts", "fixed_point", 1.0, positive=True))
    fixed = FixedPointConfig(policy, auto, budget)

    # --- experiments ---
    et = _table(data, "experiments")
    _unknown_keys(et, {"reproduce", "sensitivity_sweep", "step_response", "float_vs_fixed", "verify_samples_c",
                       "verify_samples_verilog", "verilog"}, "experiments")
    exp = ExperimentConfig(
        _bool(et, "reproduce", "experiments", False), _bool(et, "sensitivity_sweep", "experiments", False),
        _bool(et, "step_response", "experiments", True), _bool(et, "float_vs_fixed", "experiments", True),
        int(_num(et, "verify_samples_c", "experiments", 1_000_000, integer=True, lo=_budget.MIN_VERIFY_SAMPLES,
                 hi=_budget.MAX_VERIFY_SAMPLES_C)),
        int(_num(et, "verify_samples_verilog", "experiments", 100_000, integer=True, lo=_budget.MIN_VERIFY_SAMPLES,
                 hi=_budget.MAX_VERIFY_SAMPLES_VERILOG)),
        _bool(et, "verilog", "experiments", True),
    )
    seq_parts = tuple(b.name for b in controller.blocks)
    return Spec(name, controller, design, seq_parts, shaping, plant, method, prewarp, loop, fixed, exp, kp_auto, source)


#: The crossover frequency must lie where :func:`resetfx.analysis.hosidf.crossover_hz` searches for it.
WC_RANGE_HZ = (0.01, 1.0e5)


def _picglp(ct: dict, plant_ss: model.StateSpace, name: str):
    """The PI+CgLp of ``[controller]``: (design, controller, shaping, kp_auto).  ``kp = "auto"``
    tunes the controller that is built (its own sequence, with or without a reset element) for the
    DF crossover |L_1(j wc)| = 1; an explicit ``kp`` must give negative feedback and a crossover."""
    from resetfx.analysis.hosidf import crossover_hz, kp_for_crossover
    _unknown_keys(ct, PICGLP_KEYS, "controller")
    base = model.PiCgLpDesign()
    kw = {"wc_hz": float(_num(ct, "wc_hz", "controller", base.wc_hz, positive=True, lo=WC_RANGE_HZ[0], hi=WC_RANGE_HZ[1]))}
    for k in ("wd_hz", "wt_hz", "wr_hz", "wi_hz", "wf_hz"):
        kw[k] = _freq(ct, k, "controller", getattr(base, k))
    kw["gamma"] = float(_num(ct, "gamma", "controller", base.gamma, lo=-1, hi=1))
    kw["alpha"] = float(_num(ct, "alpha", "controller", base.alpha, positive=True, lo=1e-6, hi=1e6))
    a = ct.get("a", "auto")
    if a == "auto":
        from resetfx.analysis.hosidf import shaping_a_for
        kw["a"] = shaping_a_for(kw["wc_hz"], kw["wf_hz"])
    else:
        kw["a"] = float(_num(ct, "a", "controller", positive=True, lo=1e-6, hi=1e6))
    if kw["wt_hz"] <= kw["wd_hz"]:
        raise SpecError("controller.wt_hz", f"taming frequency {kw['wt_hz']} Hz must exceed wd_hz = {kw['wd_hz']} Hz",
                        f"> {kw['wd_hz']}")
    seq = model.parse_sequence(ct.get("sequence", 1))
    for i, p in enumerate(seq):
        if p not in ("lead", "lag", "reset"):
            raise SpecError(f"controller.sequence[{i}]", f"unknown part {p!r} of a PI+CgLp", "lead, lag, reset")
    if "lag" not in seq:
        # kp lives in the PI ("lag") part: without it kp, tuned or given, would silently do nothing
        raise SpecError("controller.sequence", f"{list(seq)} has no 'lag' part, which carries kp",
                        "a sequence with 'lag' (or a custom controller)")
    shaping = _bool(ct, "shaping", "controller", False)
    if shaping and "reset" not in seq:
        raise SpecError("controller.shaping", f"the sequence {list(seq)} has no reset element for the shaping filter "
                        "to trigger", "false, or a sequence with 'reset'")
    # the sign of Kp that gives negative feedback: the plant's DC gain (finite: the plant is stable)
    dc = plant_ss.eval_s(0.0).real
    sign = -1.0 if dc < 0 else 1.0
    kp = ct.get("kp", "auto")
    if kp == "auto":
        # L_1 depends on which parts are built, not on their order (the reset element's DF sees a
        # sinusoid wherever it sits), so the parts are tuned in sequence 1's order: the same Kp to
        # the last bit for the four paper orderings, hence the same committed generated code
        canonical = [p for p in model.SEQUENCES[1] if p in seq]
        d0 = model.PiCgLpDesign(**kw, kp=sign)
        kw["kp"] = sign * abs(kp_for_crossover(d0, plant_ss, sequence=canonical, shaping=shaping))
    else:
        kw["kp"] = float(_num(ct, "kp", "controller"))
        if kw["kp"] == 0:
            raise SpecError("controller.kp", "must be non-zero", "a non-zero number or \"auto\"")
        if kw["kp"] * dc < 0:
            raise SpecError("controller.kp", f"{kw['kp']:g} has the opposite sign of the plant's DC gain {dc:.3g}, "
                            "so the loop has positive feedback", f"{'> 0' if sign > 0 else '< 0'} for this plant, or \"auto\"")
    design = model.PiCgLpDesign(**kw)
    controller = replace(design.controller(list(seq), shaping=shaping), name=name)
    if kp != "auto":
        try:
            crossover_hz(controller, plant_ss, *WC_RANGE_HZ)
        except SpecError:
            raise SpecError("controller.kp", f"with kp = {kw['kp']:g} the DF open loop |L_1| does not cross 1 between "
                            f"{WC_RANGE_HZ[0]:g} Hz and {WC_RANGE_HZ[1]:g} Hz", "a gain that puts the crossover inside "
                            "that range, or \"auto\"") from None
    return design, controller, shaping, kp == "auto"


def _block(kind: str, name: str, t: dict, where: str) -> model.Block:
    if kind == "lead":
        return model.lead(_freq(t, "wd_hz", where), _freq(t, "wt_hz", where), name=name)
    if kind == "pi":
        return model.pi(_num(t, "kp", where), _freq(t, "wi_hz", where), name=name)
    if kind == "lag":
        return model.lag(_freq(t, "wi_hz", where), name=name)
    if kind == "lowpass":
        return model.lowpass(_freq(t, "wf_hz", where), name=name)
    if kind == "gain":
        return model.gain(_num(t, "k", where), name=name)
    if kind == "shaping":
        return model.shaping_filter(_freq(t, "wc_hz", where), _freq(t, "wf_hz", where),
                                    _num(t, "a", where, positive=True, lo=1e-6, hi=1e6), name=name)
    if kind == "tf":
        if "num" not in t or "den" not in t:
            raise SpecError(f"{where}.{'num' if 'num' not in t else 'den'}", "is required", "a list of numbers")
        return model.custom_tf(_num_list(t["num"], f"{where}.num"), _num_list(t["den"], f"{where}.den"), name=name)
    gamma = _num(t, "gamma", where, 0.0, lo=-1, hi=1)
    if kind == "fore":
        return model.fore(_freq(t, "wr_hz", where), gamma, name=name)
    if kind == "clegg":
        return model.clegg(gamma, name=name, ki=float(_num(t, "ki", where, 1.0)))
    for k in ("A", "B", "C"):
        if k not in t:
            raise SpecError(f"{where}.{k}", "is required for a general reset element", "matrices A, B, C and scalar D")
    # shapes are checked here, on the TOML lists: numpy would silently flatten a 3-D A into n x n
    A = matrix(t["A"], f"{where}.A", None, None)
    n = len(A)
    if len(A[0]) != n:
        raise SpecError(f"{where}.A", f"is {n} x {len(A[0])}", "a square n x n matrix")
    B = vector(t["B"], f"{where}.B", n)
    C = vector(t["C"], f"{where}.C", n)
    return model.reset_element(A, B, C, _num(t, "D", where, 0.0), gamma, name=name)


def counts_controller(spec: Spec) -> model.Controller:
    """The controller in the FPGA's units (encoder counts in, DAC codes out): the last block's output
    is scaled by :attr:`Spec.units_gain`.  A positive scale keeps every sign, hence every reset."""
    g = spec.units_gain
    if g == 1.0:
        return spec.controller
    last = spec.controller.blocks[-1]
    ss = last.ss
    scaled = model.StateSpace(ss.A, ss.B, tuple(c * g for c in ss.C), ss.D * g)
    blocks = spec.controller.blocks[:-1] + (replace(last, ss=scaled),)
    return model.Controller(spec.controller.name, blocks)
