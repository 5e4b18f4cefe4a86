"""The firmware a PI+CgLp spec puts on the FPGA in each of the paper's sequences: what ``generate`` writes.

Owns :class:`Firmware`: for a PI+CgLp spec, the design of its controller in sequence ``n`` (1..4), with
or without the shaping filter, made by the pipeline (:func:`resetfx.flow.pipeline.design_from_spec`:
the word-length search when the spec says ``policy = "auto"``, its prewarping, its checks), once per
(sequence, shaping) and kept (the search's outcome also on disk, between runs:
:mod:`resetfx.experiments.design_cache`); and :func:`spec_in_sequence`, the spec of that design.  For the embedded
default spec these are the designs of ``generate --paper-set`` (``generated/picglp_seqN[_shaping]``,
:func:`resetfx.flow.generate.paper_spec`: its shaping designs pipeline their multiply-accumulates to
meet the 40 MHz clock; the same IR digests: tests/experiments/test_firmware.py).

The experiments (tables, sweeps, steps, float vs fixed, calibration) run these IRs, not IRs rebuilt
from the spec's base word lengths: :func:`resetfx.experiments.paper.setup_from_spec` hands a
:class:`Firmware` to the :class:`~resetfx.experiments.paper.PaperSetup`, and copies of the setup with
another emulated plant (a calibration's) share it, so the controller is never redesigned.
Nothing here writes a file.
"""
from __future__ import annotations

from dataclasses import replace

from resetfx.core.errors import FormatError, SpecError
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.experiments.design_cache import cached_design
from resetfx.flow.pipeline import Design, design_from_spec
from resetfx.flow.generate import paper_spec
from resetfx.flow.spec import Spec, default_spec, picglp_default_name
from resetfx.model.controller import SEQUENCES, sequence_number

__all__ = ["Firmware", "is_paper_default", "spec_in_sequence"]


def spec_in_sequence(spec: Spec, sequence: int, shaping: bool) -> Spec:
    """``spec`` with its PI+CgLp in the paper's ``sequence`` (1..4), with or without the shaping filter.

    Every design parameter stays the spec's, its ``kp`` too (tuned or given: the paper ran one gain in
    every ordering; a tuned Kp is the same to the last bit in the four orderings anyway,
    :func:`resetfx.flow.spec_controller.picglp_from_table`), and its name, unless the spec gave none
    (then ``picglp_seq<N>[_shaping]``, as ``generate --paper-set`` names them).  The embedded default
    spec (:func:`is_paper_default`) gives the paper set's own specs (:func:`resetfx.flow.generate.paper_spec`, ``[hardware]
    mac_stages`` as committed), so the experiments run the committed firmware.

    Parameters
    ----------
    spec : Spec
        A PI+CgLp spec.
    sequence : int
        1..4 (paper Table I).
    shaping : bool
        The shaping filter decides the reset instants.

    Returns
    -------
    Spec
    """
    if spec.design is None:
        raise SpecError("controller.type", "the paper's sequences need the PI+CgLp structure", "pi_cglp")
    if isinstance(sequence, bool) or sequence not in SEQUENCES:
        raise SpecError("sequence", f"{sequence!r} is not one of the paper's sequences", "1, 2, 3, 4")
    if is_paper_default(spec):
        # the committed paper set, whose shaping designs are pipelined (the plain multiply-accumulate
        # misses 40 MHz on the ECP5; docs/timing.md)
        return paper_spec(sequence, bool(shaping))
    parts = SEQUENCES[sequence]
    name = spec.name
    if name == picglp_default_name(sequence_number(spec.sequence), spec.shaping):
        # a name the spec did not give follows the sequence, as in generate --paper-set (the name is
        # in the IR, hence in its digest)
        name = picglp_default_name(sequence, bool(shaping))
    controller = replace(spec.design.controller(list(parts), shaping=bool(shaping)), name=name)
    return replace(spec, name=name, controller=controller, sequence=tuple(parts), shaping=bool(shaping), bundle=None)


def is_paper_default(spec: Spec) -> bool:
    """Whether ``spec`` is the embedded default spec but for its sequence, shaping filter and name
    (the paper's PI+CgLp on the paper's stage, every other field as an empty spec file gives)."""
    d = default_spec()
    return replace(spec, name=d.name, controller=d.controller, sequence=d.sequence, shaping=d.shaping,
                   source=d.source) == d


class Firmware:
    """The designs of a PI+CgLp spec in the paper's sequences, made on first use and kept.

    Parameters
    ----------
    spec : Spec
        A PI+CgLp spec.
    design : Design, optional
        The spec's own design, already built (``resetfx build`` has it): reused for the spec's own
        sequence and shaping instead of a second search.

    Compared by identity: two setups that share a :class:`Firmware` run the same controllers.
    """

    def __init__(self, spec: Spec, design: Design | None = None):
        if spec.design is None:
            raise SpecError("controller.type", "the paper's sequences need the PI+CgLp structure", "pi_cglp")
        self.spec = spec
        self._designs: dict[tuple[int, bool], Design] = {}
        #: (sequence, shaping) -> why it runs the spec's base word lengths (no searched one met the budget)
        self.base_word_lengths: dict[tuple[int, bool], str] = {}
        own = sequence_number(spec.sequence)
        if design is not None and own is not None:
            self._designs[(own, bool(spec.shaping))] = design

    def design(self, sequence: int, shaping: bool = False) -> Design:
        """The design of sequence ``sequence`` (1..4), with or without the shaping filter."""
        key = (sequence, bool(shaping))
        if key not in self._designs:
            spec = spec_in_sequence(self.spec, sequence, shaping)
            try:
                # the search's outcome is kept on disk between runs (experiments/design_cache)
                self._designs[key] = cached_design(spec)
            except FormatError as exc:
                own = (sequence_number(self.spec.sequence), bool(self.spec.shaping))
                if key == own or not spec.fixed_point.auto:
                    raise
                # another ordering of the user's controller, compared beside it: no searched word
                # length meets the spec's error budget in that ordering (generate would refuse it),
                # so the comparison runs it at the spec's base word lengths and says so
                self._designs[key] = design_from_spec(replace(spec, fixed_point=replace(spec.fixed_point, auto=False)))
                self.base_word_lengths[key] = str(exc)
        return self._designs[key]

    def ir(self, sequence: int, shaping: bool = False) -> ControllerIR:
        """The IR of :meth:`design`: the firmware that runs."""
        return self.design(sequence, shaping).ir

    def __repr__(self) -> str:
        return f"Firmware({self.spec.name!r}, built={sorted(self._designs)})"
