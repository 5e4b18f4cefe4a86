"""The design spec: TOML in, a validated :class:`Spec` out (or one clear error naming the field).

Owns the spec format (documented in ``docs/spec.md`` and ``examples/``), its validation (unknown
keys are errors with the nearest valid key suggested; types and ranges are checked and reported
with the dotted field name and the allowed values), and the embedded default: the paper's PI+CgLp
in sequence 1 on the paper's stage.

Everything downstream receives frozen dataclasses, never the raw dict.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from resetfx.model.controller import Controller, parse_sequence, sequence_number
from resetfx.model.paper import PiCgLpDesign
from resetfx.model.statespace import StateSpace
from resetfx.core import budget as _budget
from resetfx.core.errors import SpecError, SpecTypeError
from resetfx.core.identifiers import check_identifier
from resetfx.model.hardware import FPGA_CLOCK_HZ, NI9263_RAW_SPAN_V
from resetfx.model.plant import PlantSpec
from resetfx.model.plant_forms import MAX_DELAY_PERIODS
from resetfx.fixedpoint.arithmetic import parse_overflow, parse_rounding
from resetfx.fixedpoint.mac_pipeline import MAC_STAGES
from resetfx.fixedpoint.quantise import POLICIES, WordLengthPolicy
from resetfx.fixedpoint.tunable import TunableGain
from resetfx.core.spec_values import (boolean as _bool, key_path, num as _num, read_toml, string as _str,
                                      table_of as _table, unknown_keys as _unknown_keys)
from resetfx.flow.spec_bundle import BundleSpec, bundle_spec, is_bundle
from resetfx.flow.spec_controller import custom_from_table, picglp_from_table
from resetfx.flow.spec_tunable import custom_tunable, picglp_tunable
from resetfx.flow.spec_plant import plant_from_table

# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------



# ---------------------------------------------------------------------------------------------
# The spec
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LoopSection:
    """The spec's loop, sensor and actuator sections (the emulator's loop is built from them by
    :func:`resetfx.flow.loop_setup.loop_config_from_spec`)."""

    clock_hz: float = FPGA_CLOCK_HZ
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
    """A validated design spec: everything the pipeline needs, as frozen data (made by :func:`parse_spec`).

    Attributes
    ----------
    name : str
        C prefix and Verilog module name (an identifier of every target).
    controller : Controller
        The continuous-time controller, in the plant's units (the parts in their sequence).
    design : PiCgLpDesign or None
        The paper's PI+CgLp parameters, or None for a ``custom`` controller.
    sequence : tuple of str
        The order of the parts (e.g. ``("lead", "reset", "lag")``).
    shaping : bool
        Whether the shaping filter C_s decides the reset instants.
    plant : PlantSpec
        The plant P(s) (transfer function or state space, input delay, gain reference: ``docs/plants.md``)
        and its input/output units (counts of the paper's 100 nm encoder; the loop's own encoder is set
        by :func:`resetfx.flow.loop_setup.loop_config_from_spec`).
    method : str
        Discretisation method: ``"tustin"``, ``"zoh"`` or ``"matched"``.
    prewarp_hz : float or None
        Tustin prewarping frequency in Hz, or None.
    loop : LoopSection
        Clock, loop rate, encoder and DAC of the FPGA loop.
    fixed_point : FixedPointConfig
        Word-length policy, error budget in DAC counts, rounding and overflow.
    experiments : ExperimentConfig
        Which closed-loop experiments ``resetfx build`` runs, and verification sample counts.
    kp_auto : bool
        Whether ``Kp`` (pi_cglp) or a custom controller's ``"auto"`` gain was tuned for the DF
        crossover at ``wc_hz``.
    source : str
        Where the spec came from (a file name or the embedded default).
    tuned_gain : str or None
        The custom controller's tuned gain as ``"<block>.<key>"`` (``"g.k"``), or None.
    tunable : TunableGain or None
        The gain that may change at run time within its declared interval (``[controller] tunable``,
        :mod:`resetfx.flow.spec_tunable`), or None.
    bundle : BundleSpec or None
        The members of a bundle spec (``[controller] bundle``, :mod:`resetfx.flow.spec_bundle`); the
        spec itself is then its first member, which the commands that take one design use.
    """
    name: str
    controller: Controller
    design: PiCgLpDesign | None
    sequence: tuple[str, ...]
    shaping: bool
    plant: PlantSpec
    method: str
    prewarp_hz: float | None
    loop: LoopSection
    fixed_point: FixedPointConfig
    experiments: ExperimentConfig
    kp_auto: bool
    source: str = "<embedded default: the paper's PI+CgLp, sequence 1>"
    tuned_gain: str | None = None
    tunable: TunableGain | None = None
    bundle: BundleSpec | None = None

    @property
    def units_gain(self) -> float:
        """Factor from the plant's units to the controller IR's counts -> DAC codes.

        The controller is designed for P(s) in ``plant.input_unit`` per ``plant.output_unit``; the
        FPGA computes DAC codes from encoder counts, so its gain is C times
        (codes per plant input unit) x (plant output units per encoder count)."""
        return _codes_per_input_unit(self.plant.input_unit, self.loop) * _output_units_per_count(self.plant.output_unit, self.loop)



def _codes_per_input_unit(unit: str, loop: LoopSection) -> float:
    return 1.0 if unit == "dac_code" else 1.0 / loop.dac_lsb_v


def _output_units_per_count(unit: str, loop: LoopSection) -> float:
    scale = {"counts": None, "m": 1.0, "mm": 1e3, "um": 1e6}[unit]
    return 1.0 if scale is None else loop.encoder_resolution_m * scale


TOP_KEYS = {"name", "controller", "plant", "discretisation", "loop", "sensor", "actuator", "fixed_point", "hardware",
            "experiments"}
def picglp_default_name(sequence: int | None, shaping: bool) -> str:
    """The name of a PI+CgLp spec that gives none: ``picglp_seq<N>`` (``picglp`` for an ordering
    that is not one of the paper's), ``_shaping`` appended with the shaping filter."""
    return (f"picglp_seq{sequence}" if sequence else "picglp") + ("_shaping" if shaping else "")


def default_spec() -> Spec:
    """The embedded default: the paper's PI+CgLp in sequence 1 on the paper's stage.

    Returns
    -------
    Spec
        The same spec as an empty TOML file gives.
    """
    return parse_spec({}, source="<embedded default: the paper's PI+CgLp, sequence 1>")


def load_spec(path: str | Path | None) -> Spec:
    """Read and validate a TOML spec file (at most 1 MiB).

    Parameters
    ----------
    path : str, Path or None
        The file, or None for the embedded default (:func:`default_spec`).

    Returns
    -------
    Spec
        The validated spec.

    Raises
    ------
    SpecError
        One line naming the field and the allowed values (exit status 2 in the CLI).
    """
    if path is None:
        return default_spec()
    data, source = read_toml(path)
    return parse_spec(data, source=source, base_dir=Path(path).parent)


def parse_spec(data: dict, source: str = "<dict>", base_dir: str | Path | None = None) -> Spec:
    """Validate a spec given as a dict (the parsed TOML); unknown keys are errors.

    Parameters
    ----------
    data : dict
        The spec's tables and keys, as ``tomllib`` returns them (every key optional).
    source : str
        Where ``data`` came from, kept in :attr:`Spec.source` for reports.
    base_dir : str, Path or None
        The folder a relative ``[plant] mat`` path is relative to; None: the folder of ``source``
        when it is a file name (not ``<...>``), else the current folder.

    Returns
    -------
    Spec
        The validated spec.

    Raises
    ------
    SpecError
        One line naming the dotted field and the allowed values.
    """
    if is_bundle(data):
        # several designs switched at run time: one spec per member, the first stands for them all
        bundle, first = bundle_spec(data, lambda d: parse_spec(d, source, base_dir))
        return replace(first, bundle=bundle)
    _unknown_keys(data, TOP_KEYS, "")
    ct0 = data.get("controller", {}) if isinstance(data.get("controller", {}), dict) else {}
    default_name = "resetfx_ctrl"
    if ct0.get("type", "pi_cglp") == "pi_cglp":
        try:
            n = sequence_number(parse_sequence(ct0.get("sequence", 1)))
        except SpecError:
            n = None
        default_name = picglp_default_name(n, ct0.get("shaping") is True)
    name = check_identifier(data.get("name", default_name), "name")

    # --- plant (needed to tune Kp): one form of num/den, A/B/C/D or a .mat file (flow/spec_plant.py)
    if base_dir is None and source and not source.startswith("<"):
        base_dir = Path(source).parent
    plant, gain_ref_given = plant_from_table(_table(data, "plant"), base_dir)

    # --- controller ---
    ct = _table(data, "controller")
    ctype = _str(ct, "type", "controller", "pi_cglp", ("pi_cglp", "custom"))
    design = None
    kp_auto = False
    tuned_gain = None
    if ctype == "pi_cglp":
        design, controller, shaping, kp_auto = picglp_from_table(ct, plant, name)
        tunable = picglp_tunable(ct, design.kp)
    else:
        controller, shaping, tuned_gain = custom_from_table(ct, plant.ss(), name)
        kp_auto = tuned_gain is not None
        tunable = custom_tunable(ct, controller)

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
    clock = float(_num(lt, "clock_hz", "loop", FPGA_CLOCK_HZ, lo=1e3, hi=1e10))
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
    # --- hardware: the datapath's schedule (the same arithmetic, more or fewer clock cycles) ---
    ht = _table(data, "hardware")
    _unknown_keys(ht, {"mac_stages"}, "hardware")
    kw["mac_stages"] = int(_num(ht, "mac_stages", "hardware", 1, integer=True, lo=MAC_STAGES[0], hi=MAC_STAGES[-1]))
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
    max_delay = MAX_DELAY_PERIODS / loop.rate_hz
    if plant.input_delay_s > max_delay:
        raise SpecError("plant.input_delay_s", f"{plant.input_delay_s:g} s is more than {MAX_DELAY_PERIODS} loop periods",
                        f"0 .. {max_delay:g} s at {loop.rate_hz:g} Hz")
    if plant.integrators != 0 and not gain_ref_given and design is not None:
        # an integrating plant has no DC gain: read it at the PI+CgLp's crossover (docs/plants.md)
        plant = replace(plant, gain_ref_hz=design.wc_hz)
    spec = Spec(name, controller, design, seq_parts, shaping, plant, method, prewarp, loop, fixed, exp, kp_auto, source, tuned_gain,
                tunable)
    if plant.unstable():
        # the DAC update is not known before the IR is built: the tick of the latency budget if
        # there is one, else tick 0; the pipeline checks again at the IR's own latency
        tick = loop.latency_budget_cycles or 0
        check_unstable_plant(spec, tick, f"DAC update at tick {tick} of {loop.ticks_per_period}, checked again at the "
                             "datapath's latency when the design is built")
    return spec


def check_unstable_plant(spec: Spec, latency_ticks: int, when: str) -> None:
    """For an open-loop unstable plant: the linear closed loop of the spec's discretised controller
    (with each reset element's DF) and the exact sampled plant must be stable
    (:mod:`resetfx.analysis.loop_stability` says exactly what is checked).

    Parameters
    ----------
    spec : Spec
        The spec (its controller, discretisation, loop and plant).
    latency_ticks : int
        The DAC update tick within the period.
    when : str
        Named in the refusal.

    Raises
    ------
    SpecError
        ``plant``, when the linearised closed loop is unstable.
    """
    from resetfx.analysis.loop_stability import check_closed_loop
    from resetfx.model.discretise import discretise
    cc = counts_controller(spec)
    dc = discretise(cc, spec.loop.rate_hz, spec.method, spec.prewarp_hz)
    # the spec's own 'counts' are counts of its encoder: the loop_setup's plant (same resolution)
    plant = replace(spec.plant, counts_resolution_m=spec.loop.encoder_resolution_m)
    check_closed_loop(cc, dc, plant, 1.0 / spec.loop.rate_hz, latency_ticks / spec.loop.clock_hz,
                      plant.input_per_code(spec.loop.dac_lsb_v), plant.output_to_counts(spec.loop.encoder_resolution_m),
                      when)


def counts_controller(spec: Spec) -> Controller:
    """The controller in the FPGA's units (encoder counts in, DAC codes out): the last block's output
    is scaled by :attr:`Spec.units_gain`.  A positive scale keeps every sign, hence every reset."""
    g = spec.units_gain
    if g == 1.0:
        return spec.controller
    last = spec.controller.blocks[-1]
    ss = last.ss
    scaled = StateSpace(ss.A, ss.B, tuple(c * g for c in ss.C), ss.D * g)
    blocks = spec.controller.blocks[:-1] + (replace(last, ss=scaled),)
    return Controller(spec.controller.name, blocks)
