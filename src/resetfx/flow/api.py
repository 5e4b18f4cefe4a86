"""The Python API's glue: the pipeline the CLI runs, as a few functions that take Python objects.

Owns the functions ``import resetfx`` exposes where the stages' own functions are clumsy to chain:
:func:`spec` (a spec from a file, a dict or keyword arguments, with plants and blocks given as
python-control / scipy.signal objects or numpy arrays), :func:`plant`, :func:`design` (spec -> quantised
IR), :func:`build_ir`, :func:`analyse`, :func:`verify`, :func:`simulate` and :func:`compare`.  Each is
a thin layer over the stage that owns the work; none writes a file (writing generated code is
:func:`resetfx.reports.api_files.generate`, through an :class:`~resetfx.reports.outputs.OutputDir`).

Python objects become the spec's own numbers *before* the spec is validated
(:mod:`resetfx.model.lti_objects`), so a design built here goes through exactly the checks and the
arithmetic of the same design written in TOML: same spec, same IR digest.  ``docs/api.md`` shows it.
"""
from __future__ import annotations

import math
from pathlib import Path

from resetfx.core.errors import SpecError
from resetfx.core.spec_values import plain, read_toml
from resetfx.emulation.batch import LoopResult, simulate as _simulate_loop
from resetfx.emulation.config import Scenario
from resetfx.fixedpoint import quantise
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.flow import compare as _compare
from resetfx.flow.loop_setup import closed_loop_error_trace, loop_config_from_spec
from resetfx.flow.pipeline import Design, design_from_spec
from resetfx.flow.spec import Spec, parse_spec
from resetfx.model.discretise import DiscreteController, parse_method
from resetfx.model.lti_objects import block_fields, is_lti, plant_fields, spec_plant_keys
from resetfx.model.plant import PlantSpec

__all__ = ["spec", "plant", "design", "build_ir", "load_ir", "analyse", "verify", "simulate", "compare", "as_design"]

#: An IR file is machine-written and small; anything larger is refused before it is read.
MAX_IR_BYTES = 16 << 20

#: The loop rate of a spec that does not set ``[loop] rate_hz`` (that of :class:`resetfx.flow.spec.LoopSection`).
DEFAULT_RATE_HZ = 20_000.0


def plant(system, den=None, *, input_unit: str = "dac_code", output_unit: str = "counts",
          input_delay_s: float = 0.0, gain_ref_hz: float | None = None, period_s: float | None = None) -> PlantSpec:
    """A plant from a python-control / scipy.signal system, or from its coefficients.

    Parameters
    ----------
    system : object
        A python-control ``TransferFunction``/``StateSpace``, a scipy.signal ``lti``/``dlti``, a pair
        ``(num, den)`` or quadruple ``(A, B, C, D)`` of arrays, or the numerator (list or numpy array)
        when ``den`` is given.
    den : array_like, optional
        The denominator (highest power of s first), when ``system`` is the numerator.
    input_unit : {"dac_code", "V"}
        What the plant input means (``docs/units.md``).
    output_unit : {"counts", "m", "mm", "um"}
        What the plant output means.
    input_delay_s : float
        A pure delay at the plant input, seconds (``[plant] input_delay_s``, ``docs/plants.md``).
    gain_ref_hz : float, optional
        Where the plant's gain is read (``[plant] gain_ref_hz``); None: DC, or for an integrating plant
        the default of :class:`~resetfx.model.plant.PlantSpec` (a spec sets it to its ``wc_hz``).
    period_s : float, optional
        The loop period: a discrete-time ``system`` sampled at it is converted to continuous time by
        the inverse zero-order hold; any other discrete system is refused.

    Returns
    -------
    PlantSpec
        The plant in the form given: a transfer function keeps its coefficients, a state space its
        matrices (``PlantSpec(a=, b=, c=, d=)``).

    Raises
    ------
    SpecError
        Not a SISO linear system, discrete at another sampling time (names ``plant``), or a bad delay
        or gain reference.
    """
    return PlantSpec(**_plant_keys(system, den, period_s), input_unit=input_unit, output_unit=output_unit,
                     input_delay_s=input_delay_s, gain_ref_hz=gain_ref_hz)


def _plant_keys(system, den, period_s) -> dict:
    # the one place a plant object becomes PlantSpec keys: num/den for a transfer function, a/b/c/d
    # for a state space (model.lti_objects.plant_fields keeps the form the object was given in)
    return plant_fields(system, den, "plant", period_s=period_s)


#: The [plant] keys that say what the plant *is*: a new plant replaces all of them.
_FORM_KEYS = ("num", "den", "A", "B", "C", "D", "mat")


def _plant_table(p, period_s) -> dict:
    """The ``[plant]`` table (spec keys) of a PlantSpec, a dict or a system object."""
    if isinstance(p, PlantSpec):
        if p.counts_resolution_m != PlantSpec().counts_resolution_m:
            raise SpecError("plant.counts_resolution_m", f"{p.counts_resolution_m:g} m is not expressible in a spec",
                            "the default (the spec's [plant] has no such key)")
        if p.form == "ss":
            t = spec_plant_keys({"a": [list(r) for r in p.a], "b": list(p.b), "c": list(p.c), "d": p.d})
        else:
            t = {"num": list(p.num), "den": list(p.den)}
        t.update(input_unit=p.input_unit, output_unit=p.output_unit, input_delay_s=p.input_delay_s)
        if p.gain_ref_hz is not None:
            t["gain_ref_hz"] = p.gain_ref_hz
        return t
    if isinstance(p, dict):
        return dict(p)
    return spec_plant_keys(_plant_keys(p, None, period_s))


def _period_s(data: dict) -> float | None:
    lt = data.get("loop", {})
    rate = plain(lt.get("rate_hz", DEFAULT_RATE_HZ)) if isinstance(lt, dict) else None
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate <= 0:
        return None          # parse_spec names the bad rate
    return 1.0 / rate


def _controller_table(ct, data: dict, period_s) -> dict:
    if not isinstance(ct, dict):
        raise SpecError("controller", f"expected a table (dict), got {type(ct).__name__}",
                        "a dict like the spec's [controller] table")
    blocks = ct.get("blocks")
    if not isinstance(blocks, dict) or not any(is_lti(b) or isinstance(b, tuple) for b in blocks.values()):
        return ct
    dt = data.get("discretisation", {}) if isinstance(data.get("discretisation", {}), dict) else {}
    method = parse_method(dt.get("method", "tustin"), "discretisation.method")
    prewarp = plain(dt.get("prewarp_hz"))
    prewarp = float(prewarp) if isinstance(prewarp, (int, float)) and not isinstance(prewarp, bool) else None
    out = {}
    for name, b in blocks.items():
        if is_lti(b) or isinstance(b, tuple):
            # a system object is a "tf" block, a state-space object an "ss" block
            b = block_fields(b, f"controller.blocks.{name}", period_s=period_s, method=method, prewarp_hz=prewarp)
        out[name] = b
    return {**ct, "blocks": out}


def spec(source=None, *, plant=None, controller=None, **tables) -> Spec:
    """A validated spec from a TOML file, a dict, keyword arguments, or a mix of them.

    Parameters
    ----------
    source : str, Path, dict or Spec, optional
        A TOML file, or a dict of the spec's tables (as ``tomllib`` gives them; numpy arrays and
        numpy scalars allowed), or a :class:`Spec` (returned as it is when nothing else is given).
        None: start from the embedded default (the paper's PI+CgLp).
    plant : object, optional
        The plant: a :class:`~resetfx.model.plant.PlantSpec` (:func:`plant`), a python-control or
        scipy.signal system, ``(num, den)`` / ``(A, B, C, D)``, or the ``[plant]`` table as a dict.
        A system object replaces the plant's form (``num``/``den``, ``A``..``D`` or ``mat``: a transfer
        function becomes ``num``/``den``, a state space ``A``, ``B``, ``C``, ``D``) and keeps the other
        keys of ``source``'s plant table (units, ``input_delay_s``, ``gain_ref_hz``).
    controller : dict, optional
        The ``[controller]`` table.  A block of a ``custom`` controller may be a python-control or
        scipy.signal system (or a ``(num, den)`` / ``(A, B, C, D)`` tuple): a transfer function becomes a
        ``kind = "tf"`` block, a state space a ``kind = "ss"`` block.
    **tables
        Further top-level keys or tables (``name``, ``loop``, ``discretisation``, ``fixed_point``,
        ``experiments``, ...); a table given here updates the keys of ``source``'s table.

    Returns
    -------
    Spec
        The validated spec; the same one the equivalent TOML file gives.

    Raises
    ------
    SpecError
        One line naming the dotted field and the allowed values.
    """
    if isinstance(source, Spec):
        if plant is None and controller is None and not tables:
            return source
        raise SpecError("spec", "a Spec cannot be changed by keywords", "a file or a dict with keywords, or a Spec alone")
    if source is None:
        data, name = {}, "<python>"
    elif isinstance(source, dict):
        data, name = dict(source), "<dict>"
    elif isinstance(source, (str, Path)):
        data, name = read_toml(source)
    else:
        raise SpecError("spec", f"expected a file name, a dict or a Spec, got {type(source).__name__}",
                        "str, pathlib.Path, dict, Spec")
    for key, value in tables.items():
        old = data.get(key)
        data[key] = {**old, **value} if isinstance(old, dict) and isinstance(value, dict) else value
    period_s = _period_s(data)
    if plant is not None:
        # a PlantSpec is the whole table; an object or a dict replaces the form and keeps the rest
        old = data.get("plant") if isinstance(data.get("plant"), dict) and not isinstance(plant, PlantSpec) else {}
        new = _plant_table(plant, period_s)
        data["plant"] = {**{k: v for k, v in old.items() if k not in _FORM_KEYS}, **new}
    if controller is not None:
        data["controller"] = controller
    if isinstance(data.get("controller"), dict):
        data["controller"] = _controller_table(data["controller"], data, period_s)
    return parse_spec(data, source=name)


def as_design(obj) -> Design:
    """A :class:`~resetfx.flow.pipeline.Design` from a Design, a Spec, a file or a dict.

    Parameters
    ----------
    obj : Design, Spec, str, Path or dict
        What to carry through the pipeline (a Design is returned as it is).

    Returns
    -------
    Design
        The spec with its discrete controller, word-length policy and quantised IR.
    """
    if isinstance(obj, Design):
        return obj
    return design_from_spec(spec(obj))


def design(source=None, *, plant=None, controller=None, **tables) -> Design:
    """Run the pipeline: spec -> discrete controller -> word lengths -> quantised IR.

    Parameters
    ----------
    source : str, Path, dict, Spec or Design, optional
        As for :func:`spec` (a Design is returned as it is).
    plant : object, optional
        As for :func:`spec`.
    controller : dict, optional
        As for :func:`spec`.
    **tables
        As for :func:`spec`.

    Returns
    -------
    Design
        ``.spec``, ``.dc`` (the float64 discrete controller), ``.policy``, ``.ir`` (the quantised IR).

    Raises
    ------
    SpecError
        A bad spec, or no word length meets the error budget.
    """
    if isinstance(source, Design) and plant is None and controller is None and not tables:
        return source
    return design_from_spec(spec(source, plant=plant, controller=controller, **tables))


def build_ir(source, policy=None) -> ControllerIR:
    """The quantised IR of a design, or of a discrete controller under a word-length policy.

    Parameters
    ----------
    source : DiscreteController, Design, Spec, str, Path or dict
        A discrete controller (then ``policy`` applies), or anything :func:`design` takes.
    policy : WordLengthPolicy, optional
        The word lengths for a discrete controller (default: ``WordLengthPolicy()``); ignored otherwise
        (a spec's policy is its ``[fixed_point]`` table).

    Returns
    -------
    ControllerIR
        The single bit-true description every back-end consumes.
    """
    if isinstance(source, DiscreteController):
        return quantise.build_ir(source, policy if policy is not None else quantise.WordLengthPolicy())
    if isinstance(source, ControllerIR):
        return source
    return as_design(source).ir


def load_ir(source) -> ControllerIR:
    """A quantised IR from an ``ir.json`` file (as ``resetfx generate`` writes it) or its parsed dict.

    Parameters
    ----------
    source : str, Path or dict
        The file, or the JSON data; validated as untrusted input (:mod:`resetfx.fixedpoint.ir_load`).

    Returns
    -------
    ControllerIR
        The IR (its ``digest()`` is the manifest's ``ir_digest``).

    Raises
    ------
    SpecError
        A missing or oversized file, bad JSON, or an IR the builder could not have made (names the JSON path).
    """
    from resetfx.fixedpoint import ir_load
    if isinstance(source, dict):
        return ir_load.from_dict(source)
    if not isinstance(source, (str, Path)):
        raise SpecError("ir", f"expected a file name or a dict, got {type(source).__name__}", "str, pathlib.Path, dict")
    p = Path(source)
    if not p.is_file():
        raise SpecError("ir", f"file {str(p)!r} not found", "an ir.json written by resetfx")
    if p.stat().st_size > MAX_IR_BYTES:
        raise SpecError("ir", f"{p.name} is {p.stat().st_size} bytes", f"an IR file of at most {MAX_IR_BYTES} bytes")
    return ir_load.from_json(p.read_text(encoding="utf-8", errors="replace"))


def analyse(source, freq_min_hz: float = 0.1, freq_max_hz: float = 1000.0, points: int = 400) -> dict:
    """DF/HOSIDF summary of a design's loop: crossover, phase margin, sensitivity peak, |L_3|.

    Parameters
    ----------
    source : Spec, Design, str, Path or dict
        The design (its continuous controller and plant).
    freq_min_hz, freq_max_hz : float
        The log grid (Hz) of the sensitivity peak and max |L_3|.
    points : int
        Grid points.

    Returns
    -------
    dict
        :func:`resetfx.analysis.margins.analysis_table` of the controller on the plant.

    Raises
    ------
    SpecError
        The controller has no or several reset elements, or no DF crossover.
    """
    from resetfx.analysis.margins import analysis_table
    s = source.spec if isinstance(source, Design) else spec(source)
    return analysis_table(s.controller, s.plant.ss(), freq_min_hz, freq_max_hz, points)


def verify(source, n_c: int = 20_000, n_verilog: int = 5_000, verilog: bool = True, closed_loop: bool = True,
           seed: int = 0, workdir=None):
    """Compile the generated C (gcc) and Verilog (Verilator) and compare them with the emulator bit for bit.

    Parameters
    ----------
    source : Design, ControllerIR, Spec, str, Path or dict
        The design (an IR alone has no loop, so no closed-loop vectors).
    n_c, n_verilog : int
        Samples per target (at least 1000; the CLI's defaults are the spec's ``[experiments]``).
    verilog : bool
        Also simulate the Verilog (needs Verilator).
    closed_loop : bool
        Add the error counts of a closed-loop run as a vector family (needs the design's spec).
    seed : int
        Seed of the random vector families.
    workdir : str or Path, optional
        Where the tools build (kept); a temporary folder by default.

    Returns
    -------
    VerifyReport
        ``.ok`` and one row per target; a mismatch is a row with ``ok`` False, not an exception.
    """
    from resetfx.verification.plan import verify_design
    if isinstance(source, ControllerIR):
        ir, trace = source, None
    else:
        d = as_design(source)
        ir = d.ir
        trace = closed_loop_error_trace(d.spec, d.ir, n=min(40_000, max(1_000, n_c // 2))) if closed_loop else None
    return verify_design(ir, n_c, n_verilog, verilog, closed_loop=trace, workdir=workdir, seed=seed)


def simulate(source, scenario: Scenario | None = None, *, fixed_point: bool = True, record: bool = True,
             fast: bool | str = "auto", **scenario_keys) -> LoopResult:
    """One closed-loop run of the design on its spec's plant and loop hardware, in compiled code.

    Parameters
    ----------
    source : Design, Spec, str, Path or dict
        The design.
    scenario : Scenario, optional
        The experiment (:class:`resetfx.emulation.config.Scenario`); or give its fields as keywords.
    fixed_point : bool
        Run the quantised IR (True) or the float64 discrete controller (False).
    record : bool
        Keep the full trace (``.trace``: position, counts, error, DAC codes, resets per period).
    fast : bool or "auto"
        Use the kernel specialised for the IR (:func:`resetfx.emulation.batch.run_batch`).
    **scenario_keys
        Fields of a :class:`~resetfx.emulation.config.Scenario` (e.g. ``reference="step"``,
        ``amplitude_m=1e-6``, ``duration_s=0.05``) when ``scenario`` is None.

    Returns
    -------
    LoopResult
        ``.summary`` (statistics by name), ``.trace`` (when ``record``) and ``.scenario``.
    """
    d = as_design(source)
    if scenario is not None and scenario_keys:
        raise SpecError("scenario", "given both as a Scenario and as keywords", "one of them")
    sc = scenario if scenario is not None else Scenario(**scenario_keys)
    return _simulate_loop(d.ir if fixed_point else d.dc, loop_config_from_spec(d.spec), sc, record=record, fast=fast)


def compare(dc, ir=None, signals=None, dac_lsb_v: float | None = None, floats=None):
    """Float64 controller vs the quantised IR on the same inputs: deviation, SQNR, pole/zero shifts.

    Parameters
    ----------
    dc : Design, Spec, str, Path, dict or DiscreteController
        The design (then ``ir`` is its IR), or the float64 discrete controller.
    ir : ControllerIR, optional
        The quantised controller (required with a DiscreteController).
    signals : dict of str to ndarray, optional
        Named inputs in error counts (default: the budget signals).
    dac_lsb_v : float, optional
        Volts per DAC count (default: the design's DAC, else 20 V / 2^16).
    floats : dict, optional
        Float runs already computed (:func:`resetfx.flow.compare.float_runs`).

    Returns
    -------
    ComparisonReport
        Per-signal deviation in DAC counts and volts, SQNR in dB, resets, and every block's pole/zero
        displacement.
    """
    if not isinstance(dc, DiscreteController):
        d = as_design(dc)
        dc, ir = d.dc, d.ir if ir is None else ir
        dac_lsb_v = d.spec.loop.dac_lsb_v if dac_lsb_v is None else dac_lsb_v
    if ir is None:
        raise SpecError("ir", "is required with a DiscreteController", "the quantised IR of that controller")
    kw = {} if dac_lsb_v is None else {"dac_lsb_v": dac_lsb_v}
    return _compare.compare(dc, ir, signals, floats=floats, **kw)
