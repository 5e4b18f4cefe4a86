"""The pipeline from a spec to the quantised IR, in one place for every subcommand.

spec -> counts-scaled continuous controller -> discrete controller -> word-length policy (from the
error budget when the spec says ``policy = "auto"``) -> quantised IR.
"""
from __future__ import annotations

from dataclasses import dataclass

from .compare import SweepRow, choose_policy
from .discretise import DiscreteController, discretise
from .errors import SpecError
from .ir import ControllerIR
from .quantise import WordLengthPolicy, build_ir
from .spec import Spec, counts_controller


@dataclass(frozen=True)
class Design:
    spec: Spec
    dc: DiscreteController
    policy: WordLengthPolicy
    ir: ControllerIR
    sweep: tuple[SweepRow, ...] = ()


def discrete_controller(spec: Spec) -> DiscreteController:
    return discretise(counts_controller(spec), spec.loop.rate_hz, spec.method, spec.prewarp_hz)


def design_from_spec(spec: Spec) -> Design:
    dc = discrete_controller(spec)
    sweep: tuple = ()
    if spec.fixed_point.auto:
        policy, rows = choose_policy(dc, spec.fixed_point.error_budget_counts, spec.fixed_point.policy)
        sweep = tuple(rows)
    else:
        policy = spec.fixed_point.policy
    ir = build_ir(dc, policy)
    budget = spec.loop.latency_budget_cycles
    if budget is not None and ir.latency_cycles > budget:
        raise SpecError("loop.latency_budget_cycles", f"the datapath needs {ir.latency_cycles} cycles, more than the budget of {budget}",
                        f">= {ir.latency_cycles}")
    if ir.latency_cycles >= spec.loop.ticks_per_period:
        raise SpecError("loop.rate_hz", f"latency {ir.latency_cycles} cycles does not fit the loop period of "
                        f"{spec.loop.ticks_per_period} ticks", f"a period longer than {ir.latency_cycles} ticks")
    return Design(spec, dc, policy, ir, sweep)
