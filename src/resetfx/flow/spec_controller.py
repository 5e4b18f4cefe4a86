"""The controller tables of a spec: ``[controller]`` of type ``pi_cglp`` (the paper's PI+CgLp, with
``Kp`` tuned for the DF crossover when ``kp = "auto"``) and the ``[[controller.blocks]]`` of a ``custom``
controller, each turned into model blocks through the model's own factories.

Owns the keys each table may hold and their ranges; :mod:`resetfx.flow.spec` reads the rest of the spec.
"""
from __future__ import annotations

from dataclasses import replace

from resetfx.model.blocks import (Block, clegg, custom_tf, fore, gain, lag, lead, lowpass, pi, reset_element,
                                  shaping_filter)
from resetfx.model.controller import SEQUENCES, parse_sequence
from resetfx.model.paper import PiCgLpDesign
from resetfx.model.plant import PlantSpec
from resetfx.core.errors import SpecError
from resetfx.core.spec_values import (boolean as _bool, freq as _freq, matrix, num as _num, num_list
                                      as _num_list, unknown_keys as _unknown_keys, vector)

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


#: The crossover frequency must lie where :func:`resetfx.analysis.margins.crossover_hz` searches for it.
WC_RANGE_HZ = (0.01, 1.0e5)


def picglp_from_table(ct: dict, plant: PlantSpec, name: str):
    """The PI+CgLp of ``[controller]``: (design, controller, shaping, kp_auto).  ``kp = "auto"``
    tunes the controller that is built (its own sequence, with or without a reset element) for the
    DF crossover |L_1(j wc)| = 1 with the sign of :meth:`resetfx.model.plant.PlantSpec.feedback_sign`;
    an explicit ``kp`` must have that sign (unless the plant is open-loop unstable, when the linear
    closed-loop check decides) and give a crossover."""
    plant_ss = plant.ss()
    from resetfx.analysis.margins import crossover_hz
    from resetfx.analysis.tuning import kp_for_crossover
    _unknown_keys(ct, PICGLP_KEYS, "controller")
    base = PiCgLpDesign()
    kw = {"wc_hz": float(_num(ct, "wc_hz", "controller", base.wc_hz, positive=True, lo=WC_RANGE_HZ[0], hi=WC_RANGE_HZ[1]))}
    for k in ("wd_hz", "wt_hz", "wr_hz", "wi_hz", "wf_hz"):
        kw[k] = _freq(ct, k, "controller", getattr(base, k))
    kw["gamma"] = float(_num(ct, "gamma", "controller", base.gamma, lo=-1, hi=1))
    kw["alpha"] = float(_num(ct, "alpha", "controller", base.alpha, positive=True, lo=1e-6, hi=1e6))
    a = ct.get("a", "auto")
    if a == "auto":
        from resetfx.analysis.tuning import shaping_a_for
        kw["a"] = shaping_a_for(kw["wc_hz"], kw["wf_hz"])
    else:
        kw["a"] = float(_num(ct, "a", "controller", positive=True, lo=1e-6, hi=1e6))
    if kw["wt_hz"] <= kw["wd_hz"]:
        raise SpecError("controller.wt_hz", f"taming frequency {kw['wt_hz']} Hz must exceed wd_hz = {kw['wd_hz']} Hz",
                        f"> {kw['wd_hz']}")
    seq = parse_sequence(ct.get("sequence", 1))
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
    # the sign of Kp that gives negative feedback: the DC gain's for a stable plant, the low-frequency
    # coefficient K of K/s^n for an integrating one, flipped per real unstable pole (docs/plants.md)
    sign = plant.feedback_sign()
    kp = ct.get("kp", "auto")
    if kp == "auto":
        # L_1 depends on which parts are built, not on their order (the reset element's DF sees a
        # sinusoid wherever it sits), so the parts are tuned in sequence 1's order: the same Kp to
        # the last bit for the four paper orderings, hence the same committed generated code
        canonical = [p for p in SEQUENCES[1] if p in seq]
        d0 = PiCgLpDesign(**kw, kp=sign)
        kw["kp"] = sign * abs(kp_for_crossover(d0, plant_ss, sequence=canonical, shaping=shaping))
    else:
        kw["kp"] = float(_num(ct, "kp", "controller"))
        if kw["kp"] == 0:
            raise SpecError("controller.kp", "must be non-zero", "a non-zero number or \"auto\"")
        if kw["kp"] * sign < 0 and not plant.unstable():
            if plant.integrators == 0:
                what = f"the plant's DC gain {plant.dc_gain():.3g}"
            else:
                what = f"the plant's low-frequency gain (K/s^{plant.integrators}, sign {sign:+g})"
            raise SpecError("controller.kp", f"{kw['kp']:g} has the opposite sign of {what}, "
                            "so the loop has positive feedback", f"{'> 0' if sign > 0 else '< 0'} for this plant, or \"auto\"")
    design = PiCgLpDesign(**kw)
    controller = replace(design.controller(list(seq), shaping=shaping), name=name)
    if kp != "auto":
        try:
            crossover_hz(controller, plant_ss, *WC_RANGE_HZ)
        except SpecError:
            raise SpecError("controller.kp", f"with kp = {kw['kp']:g} the DF open loop |L_1| does not cross 1 between "
                            f"{WC_RANGE_HZ[0]:g} Hz and {WC_RANGE_HZ[1]:g} Hz", "a gain that puts the crossover inside "
                            "that range, or \"auto\"") from None
    return design, controller, shaping, kp == "auto"


def block_from_table(kind: str, name: str, t: dict, where: str) -> Block:
    """The model block of one ``[[controller.blocks]]`` table of kind ``kind`` (keys already checked
    against :data:`BLOCK_KINDS`), built by the model factory of that kind; errors name ``where``."""
    if kind == "lead":
        return lead(_freq(t, "wd_hz", where), _freq(t, "wt_hz", where), name=name)
    if kind == "pi":
        return pi(_num(t, "kp", where), _freq(t, "wi_hz", where), name=name)
    if kind == "lag":
        return lag(_freq(t, "wi_hz", where), name=name)
    if kind == "lowpass":
        return lowpass(_freq(t, "wf_hz", where), name=name)
    if kind == "gain":
        return gain(_num(t, "k", where), name=name)
    if kind == "shaping":
        return shaping_filter(_freq(t, "wc_hz", where), _freq(t, "wf_hz", where),
                              _num(t, "a", where, positive=True, lo=1e-6, hi=1e6), name=name)
    if kind == "tf":
        if "num" not in t or "den" not in t:
            raise SpecError(f"{where}.{'num' if 'num' not in t else 'den'}", "is required", "a list of numbers")
        return custom_tf(_num_list(t["num"], f"{where}.num"), _num_list(t["den"], f"{where}.den"), name=name)
    gamma = _num(t, "gamma", where, 0.0, lo=-1, hi=1)
    if kind == "fore":
        return fore(_freq(t, "wr_hz", where), gamma, name=name)
    if kind == "clegg":
        return clegg(gamma, name=name, ki=float(_num(t, "ki", where, 1.0)))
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
    return reset_element(A, B, C, _num(t, "D", where, 0.0), gamma, name=name)
