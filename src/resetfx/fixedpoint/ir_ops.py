"""The parts of the quantised controller IR: its registers and its ops, one frozen dataclass each.

Owns :class:`Register` (one storage element: format, role, proven bound, anti-windup clamp, the
codes a coefficient register accepts), :class:`Term` (one product of a node), the two op kinds
:class:`Node` and :class:`ResetTest` with what each reads, writes and holds and its one-line
formula, :class:`Step` (ops that run as one parallel assignment) and :class:`BlockInfo` (the
documentation of one controller block as realised).  What they mean together, and the IR that
holds them, is :mod:`resetfx.fixedpoint.ir` (which re-exports every name here).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

from resetfx.fixedpoint.arithmetic import Overflow, QFormat, Rounding

__all__ = ["Register", "Term", "Node", "ResetTest", "Op", "Step", "BlockInfo"]


@dataclass(frozen=True)
class Register:
    """One storage element.  ``role``: raw_input, input, state, signal, trigger, sign, flag, output,
    product (an exact product between two steps of one sample: see the module docstring), coef.

    A ``coef`` register holds a run-time coefficient: ``init`` is its nominal code and
    ``[code_min, code_max]`` the codes a write may set (both 0 for every other role)."""

    name: str
    fmt: QFormat
    role: str
    block: str = ""
    bound: float = 0.0            # proven |value| bound in real units (0 when not applicable)
    can_saturate: bool = False    # True when the format can be exceeded and the node saturates
    init: int = 0
    clamp: int = 0                # > 0: saturating writes clamp to [-clamp, clamp] LSBs (anti-windup)
    code_min: int = 0             # coef registers: the lowest code a write may set
    code_max: int = 0             # coef registers: the highest code a write may set

    def accepts(self, code: int) -> bool:
        """Whether a run-time write of ``code`` to this coefficient register takes effect: the
        rule every back-end spells (a refused write leaves the register unchanged)."""
        return self.role == "coef" and self.code_min <= int(code) <= self.code_max

    @property
    def coef_max_abs(self) -> int:
        """Largest ``|code|`` a coefficient register can hold (what every bound is computed with)."""
        return max(abs(self.code_min), abs(self.code_max))

    @property
    def fit_min(self) -> int:
        """Lowest integer a saturating write leaves in the register: ``-clamp``, or the format's minimum."""
        return -self.clamp if self.clamp else self.fmt.min_int

    @property
    def fit_max(self) -> int:
        """Highest integer a saturating write leaves in the register: ``clamp``, or the format's maximum."""
        return self.clamp if self.clamp else self.fmt.max_int


@dataclass(frozen=True)
class Term:
    """One product ``c * reg[src] * 2**align`` of a node.  ``c`` is the constant ``coef``, or, when
    ``coef_reg`` names a coefficient register, that register's current value (``coef`` then holds
    its nominal code and ``coef_fmt`` its format)."""

    coef: int
    coef_fmt: QFormat
    src: str
    align: int
    coef_real: float = 0.0        # the real-valued coefficient it approximates (documentation)
    coef_reg: str = ""            # a coefficient register multiplying src instead of coef ("" = constant)


@dataclass(frozen=True)
class Node:
    dst: str
    terms: tuple[Term, ...]
    acc_frac: int
    acc_bits: int
    shift: int
    rounding: Rounding
    overflow: Overflow
    when: str = ""                # flag register gating the node ("" = always)
    label: str = ""
    kind: str = "node"

    # What one op touches follows from the op alone, so it is defined here, once; the per-step and
    # per-IR sets every back-end uses are assembled from these by resetfx.fixedpoint.facts.
    @property
    def reads(self) -> tuple[str, ...]:
        """Registers whose values the node computes from: its term sources, coefficient registers
        and its gate flag."""
        return tuple(dict.fromkeys([t.src for t in self.terms] + [t.coef_reg for t in self.terms if t.coef_reg]
                                   + ([self.when] if self.when else [])))

    @property
    def writes(self) -> tuple[str, ...]:
        return (self.dst,)

    @property
    def holds(self) -> tuple[str, ...]:
        """The destination of a gated node, which keeps its old value while the gate is 0 (in C and
        the emulator that old value is read; in Verilog the register is simply not written)."""
        return (self.dst,) if self.when else ()

    @property
    def formula(self) -> str:
        """The node on one line, ``[if f: ]dst = rounding/overflow((c0*a + c1*b<<align) >> shift)``:
        the schedule line of :func:`to_text` and the comment above each node in generated code."""
        terms = " + ".join(f"{t.coef_reg or t.coef}*{t.src}" + (f"<<{t.align}" if t.align else "")
                           for t in self.terms) or "0"
        gate = f"if {self.when}: " if self.when else ""
        return f"{gate}{self.dst} = {self.rounding.value}/{self.overflow.value}(({terms}) >> {self.shift})"


@dataclass(frozen=True)
class ResetTest:
    flag: str
    trigger: str
    prev_sign: str
    zero_test: bool = True
    zeno_guard: bool = True
    label: str = ""
    kind: str = "reset_test"

    @property
    def reads(self) -> tuple[str, ...]:
        """The trigger and the previous sign; the flag (the previous sample's reset) only for the
        Zeno guard, the one use of it."""
        return (self.trigger, self.prev_sign) + ((self.flag,) if self.zeno_guard else ())

    @property
    def writes(self) -> tuple[str, ...]:
        return (self.flag, self.prev_sign)

    @property
    def holds(self) -> tuple[str, ...]:
        return ()


Op = Union[Node, ResetTest]


@dataclass(frozen=True)
class Step:
    ops: tuple[Op, ...]
    label: str = ""


@dataclass(frozen=True)
class BlockInfo:
    """Documentation of one controller block as realised (for reports and generated headers)."""

    name: str
    role: str
    is_reset: bool
    states: tuple[str, ...]
    input: str
    output: str
    gamma: float = 1.0
    gamma_int: int = 0
    gamma_fmt: QFormat | None = None
    trigger: str = ""
    shaping_states: tuple[str, ...] = ()
    flag: str = ""
