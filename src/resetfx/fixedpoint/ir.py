"""The quantised controller IR: the single bit-true description every back-end consumes.

The IR is plain data (frozen dataclasses): a register file, and a *schedule* of steps.  One control
sample is executed as

1. the loop writes the raw error (encoder counts, int32) into register ``ir.raw_input``;
2. the steps run in order; **each step is a parallel assignment**: every op of a step reads the
   registers as they were when the step began, and all writes land when it ends (one clock cycle
   of the Verilog datapath, a block of temporaries in C, a tmp array in the emulator);
3. the DAC code is register ``ir.output``.

Two op kinds exist:

* :class:`Node` ``dst = fit(shift_round(sum_k c_k * reg[src_k] * 2**align_k, shift), dst_fmt)`` with
  the arithmetic of :mod:`resetfx.fixedpoint.arithmetic`; if ``when`` names a flag register the node runs only
  when that flag is 1 (the reset x <- gamma x).  A saturating node clamps to the destination's
  ``[fit_min, fit_max]``: the format's range, or ``[-clamp, clamp]`` for a register with an
  anti-windup clamp (:attr:`Register.clamp`, an integrator's limit).
* :class:`ResetTest` the reset law: ``fire = ((zero_test and t == 0) or (t > 0 and p < 0) or
  (t < 0 and p > 0)) and not (zeno_guard and flag)``; then ``flag = fire``, ``prev_sign = sign(t)``
  where ``t`` is the trigger register, ``p`` the previous sign register and ``flag`` (before the
  write) the previous sample's reset.  The float64 reference decides by the same law
  (``reset_law.reset_fires`` with :attr:`ControllerIR.reset_law`).

Registers keep their values between samples (states, previous sign, reset flag).  A *product*
register (role ``product``, made by :mod:`resetfx.fixedpoint.mac_pipeline` when the spec pipelines the
multiply-accumulate) holds one exact product ``c * x`` for a later step of the same sample: it is
written by one ungated node with one term and no shift, in a format that holds the product
exactly, and read only in later steps, before its source changes; it does not persist.  As a
source of a node it contributes at most ``|c| * max|x|`` (:meth:`ControllerIR.source_max_abs`), not
its format's range, so a pipelined node keeps the accumulator of the node it came from.  The latency of
the datapath is ``len(steps)`` clock cycles: tick 0 latches the input, the DAC code is ready at
tick ``latency_cycles``.

A *coefficient register* (role ``coef``) makes a gain tunable at run time: a :class:`Term` whose
``coef_reg`` names it multiplies its source by that register's current value instead of the
constant ``coef`` (which holds the register's nominal code).  No op writes a coefficient register;
the outside writes it between samples (a C setter, a Verilog write port into a shadow register
applied at the strobe edge, a schedule of writes in the emulator), and a write is accepted only
when its code lies in the register's declared codes ``[code_min, code_max]``
(:meth:`Register.accepts`); a refused write leaves the gain unchanged.  Every bound (the
accumulators, the range proof) holds for every code of that interval.

The IR serialises to JSON and back losslessly (:func:`to_json`, :func:`resetfx.fixedpoint.ir_load.from_json`) and has a
canonical text form for reviews and golden tests (:func:`to_text`); its hash identifies generated
code in manifests.

What one op reads and writes, and its one-line formula, are properties of the op (``reads``,
``writes``, ``holds``, :attr:`Node.formula`).  What follows from the whole IR and every back-end needs
(per-step reads and writes, the carried registers, accumulator bounds, the schedule length) is
computed once per IR by :func:`resetfx.fixedpoint.facts.facts`.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

from resetfx.core.errors import FormatError
from resetfx.fixedpoint.arithmetic import (ACC_MAGNITUDE_LIMIT_BITS, Overflow, QFormat, bits_for_int_range,
                                           magnitude_bound)
# the IR's parts live in their own module; they are the IR's vocabulary, so they are named from here too
from resetfx.fixedpoint.ir_ops import BlockInfo, Node, Op, Register, ResetTest, Step, Term  # noqa: F401

IR_VERSION = 3          # 2: registers carry their anti-windup clamp; 3: coefficient registers
#: The oldest IR version written and read: an IR without coefficient registers is written as
#: version 2, byte for byte what resetfx wrote before version 3 existed (:func:`required_version`).
MIN_IR_VERSION = 2
#: Coefficient registers are written through a 32-bit port (the C setter's ``int32_t``, the
#: Verilog ``<name>_wr_data``): at most this many bits.
COEF_PORT_BITS = 32


@dataclass(frozen=True)
class ControllerIR:
    """The quantised controller: the single source of truth every back-end renders or runs.

    Attributes
    ----------
    name : str
        Controller name (C prefix, Verilog module).
    fs_hz : float
        Sample rate in Hz.
    method : str
        Discretisation method the coefficients came from.
    registers : tuple of Register
        Every register with its Q format, role, proven bound and initial value.
    steps : tuple of Step
        The schedule: one step per FPGA cycle, each a tuple of nodes (multiply-accumulate, requantise)
        and reset tests.
    blocks : tuple of BlockInfo
        Which registers belong to which block of the controller (for reports and the reset law).
    raw_input : str
        The register holding the encoder error counts.
    output : str
        The register holding the DAC code.
    meta : tuple of (str, str)
        Free-text facts (policy, source); safe characters only.
    version : int
        IR format version.
    """
    name: str
    fs_hz: float
    method: str
    registers: tuple[Register, ...]
    steps: tuple[Step, ...]
    blocks: tuple[BlockInfo, ...]
    raw_input: str
    output: str
    meta: tuple[tuple[str, str], ...] = ()
    version: int = 0              # 0: the lowest version that expresses this IR (required_version)
    _index: dict = field(default=None, compare=False, hash=False, repr=False)
    _max_abs: dict = field(default=None, compare=False, hash=False, repr=False)
    _digest: str | None = field(default=None, init=False, compare=False, hash=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_index", {r.name: i for i, r in enumerate(self.registers)})
        if self.version == 0:
            object.__setattr__(self, "version", required_version(self.registers))
        object.__setattr__(self, "_max_abs", _source_magnitudes(self))
        validate(self)

    def source_max_abs(self, name: str) -> int:
        """Largest ``|integer|`` register ``name`` holds when a node reads it: its format's
        ``max_abs``, or for a product register the exact ``|c| * max|x| * 2**align`` of the node
        that writes it (what every accumulator bound of the IR is computed from)."""
        return self._max_abs[name]

    @property
    def latency_cycles(self) -> int:
        return len(self.steps)

    def reg(self, name: str) -> Register:
        return self.registers[self._index[name]]

    def reg_index(self, name: str) -> int:
        return self._index[name]

    @property
    def state_registers(self) -> tuple[Register, ...]:
        """Registers that persist between samples (what the bit-exact checks compare); product
        registers do not: each sample writes them before it reads them."""
        return tuple(r for r in self.registers if r.role in ("state", "sign", "flag", "coef"))

    @property
    def coef_registers(self) -> tuple[Register, ...]:
        """The run-time coefficient registers (written between samples, never by an op)."""
        return tuple(r for r in self.registers if r.role == "coef")

    def coef_bound(self, t: Term) -> int:
        """Largest ``|c|`` of a term's coefficient: ``|coef|``, or the largest code its coefficient
        register may hold (accumulators and proofs are sized with it)."""
        return self.reg(t.coef_reg).coef_max_abs if t.coef_reg else abs(t.coef)

    @property
    def nodes(self) -> tuple[Node, ...]:
        return tuple(op for s in self.steps for op in s.ops if isinstance(op, Node))

    @property
    def wrapping_registers(self) -> frozenset[str]:
        """Registers some node writes with ``Overflow.WRAP``: past their format they wrap, they do
        not saturate (what the text form and the generated headers say of them)."""
        return frozenset(n.dst for n in self.nodes if n.overflow is Overflow.WRAP)

    @property
    def reset_law(self) -> tuple[bool, bool]:
        """``(zero_test, zeno_guard)`` of the IR's reset tests: what a float reference of this IR
        (``discretise.FloatController``, ``float_controller.FloatLoopController``) must use.  An IR without
        reset tests gives the defaults; reset tests with different switches raise, since the
        float references take one law for all their reset elements."""
        laws = {(op.zero_test, op.zeno_guard) for s in self.steps for op in s.ops if isinstance(op, ResetTest)}
        if len(laws) > 1:
            raise FormatError(f"IR {self.name}: its reset tests use different laws {sorted(laws)} (zero_test, "
                              f"zeno_guard); a float reference has one law for every reset element")
        return (bool(next(iter(laws))[0]), bool(next(iter(laws))[1])) if laws else (True, True)

    def meta_dict(self) -> dict:
        return dict(self.meta)

    def digest(self) -> str:
        """The first 16 hex digits of the SHA-256 of :func:`to_json`: kept after the first call (the
        IR is frozen, and a run asks for it tens of times: the kernels' and the designs' cache keys)."""
        if self._digest is None:
            object.__setattr__(self, "_digest", hashlib.sha256(to_json(self).encode()).hexdigest()[:16])
        return self._digest


def required_version(registers) -> int:
    """The lowest IR version that expresses an IR with these registers: 3 with a coefficient
    register, else 2 (so an IR without one is written exactly as before version 3)."""
    return 3 if any(r.role == "coef" for r in registers) else 2


def _validate_coefs(ir: ControllerIR) -> None:
    """Coefficient registers: declared codes inside the format and around the nominal code, at most
    :data:`COEF_PORT_BITS` bits, never written by an op, read only as term coefficients."""
    if not MIN_IR_VERSION <= ir.version <= IR_VERSION or ir.version < required_version(ir.registers):
        raise FormatError(f"IR version {ir.version}: versions {MIN_IR_VERSION}..{IR_VERSION} are supported, and "
                          f"coefficient registers need version {required_version(ir.registers)}")
    for r in ir.registers:
        if r.role == "coef":
            if not (r.fmt.signed and r.fmt.word_bits <= COEF_PORT_BITS):
                raise FormatError(f"IR register {r.name}: a coefficient register is signed, at most {COEF_PORT_BITS} bits")
            if not (r.fmt.min_int <= r.code_min <= r.init <= r.code_max <= r.fmt.max_int):
                raise FormatError(f"IR register {r.name}: codes {r.code_min}..{r.code_max} must hold the nominal "
                                  f"code {r.init} and lie in {r.fmt.q()}")
        elif r.code_min or r.code_max:
            raise FormatError(f"IR register {r.name}: only a coefficient register declares codes")
    coefs = {r.name for r in ir.coef_registers}
    for nd in ir.nodes:
        if nd.dst in coefs:
            raise FormatError(f"IR node {nd.dst}: a coefficient register is written between samples, not by a node")
        if nd.when in coefs or any(t.src in coefs for t in nd.terms):
            raise FormatError(f"IR node {nd.dst}: a coefficient register is read only as a term's coefficient")
        for t in nd.terms:
            if t.coef_reg and (t.coef_reg not in coefs or t.coef_fmt != ir.reg(t.coef_reg).fmt
                               or t.coef != ir.reg(t.coef_reg).init):
                raise FormatError(f"IR node {nd.dst}: term of {t.src} names {t.coef_reg!r}, which must be a "
                                  f"coefficient register, with its format and its nominal code as coef")
    for op in (op for s in ir.steps for op in s.ops if isinstance(op, ResetTest)):
        if {op.flag, op.trigger, op.prev_sign} & coefs:
            raise FormatError(f"IR reset test {op.flag}: a coefficient register is read only as a term's coefficient")


def _source_magnitudes(ir: ControllerIR) -> dict[str, int]:
    """:meth:`ControllerIR.source_max_abs` of every register.  A product register's is derived from
    the one node writing it (whether its format holds that is checked by :func:`_validate_products`);
    a product whose writer is not of that shape gets its format's range here, and is refused there."""
    out = {r.name: r.fmt.max_abs for r in ir.registers}
    for step in ir.steps:
        for op in step.ops:
            if (isinstance(op, Node) and op.dst in ir._index and ir.reg(op.dst).role == "product"
                    and len(op.terms) == 1 and op.terms[0].src in ir._index
                    and ir.reg(op.terms[0].src).role != "product"):
                t = op.terms[0]
                # a run-time coefficient: the product of its largest declared code
                c = ir.reg(t.coef_reg).coef_max_abs if t.coef_reg in ir._index else t.coef
                out[op.dst] = magnitude_bound([(c, out[t.src], t.align)])
    return out


def _validate_products(ir: ControllerIR) -> None:
    """The rules of product registers (module docstring): one writer of one exact term, read only
    in later steps of the sample, while its source is unchanged."""
    writers: dict[str, list[tuple[int, Node]]] = {}
    readers: dict[str, list[int]] = {}
    written_in: dict[str, set[int]] = {}
    for si, step in enumerate(ir.steps):
        for op in step.ops:
            for w in op.writes:
                written_in.setdefault(w, set()).add(si)
            if isinstance(op, Node):
                writers.setdefault(op.dst, []).append((si, op))
            for r in op.reads:
                readers.setdefault(r, []).append(si)
    for r in ir.registers:
        if r.role != "product":
            continue
        where = f"IR product register {r.name}"
        w = writers.get(r.name, [])
        if len(w) != 1 or len(written_in.get(r.name, ())) != 1:
            raise FormatError(f"{where}: must be written by exactly one node, once per sample")
        si, nd = w[0]
        if len(nd.terms) != 1 or nd.shift != 0 or nd.when:
            raise FormatError(f"{where}: its node must be one ungated term with shift 0 (an exact product)")
        src = nd.terms[0].src
        if ir.reg(src).role == "product":
            raise FormatError(f"{where}: the product of another product register")
        if not r.fmt.signed or r.clamp or r.init or bits_for_int_range(ir.source_max_abs(r.name)) > r.fmt.word_bits:
            raise FormatError(f"{where}: {r.fmt.q()} must be signed, unclamped, initially 0 and hold the exact "
                              f"product (|value| <= {ir.source_max_abs(r.name)})")
        later = readers.get(r.name, [])
        if any(k <= si for k in later):
            raise FormatError(f"{where}: read in step {min(later)}, not after step {si} that writes it")
        changed = sorted(k for k in written_in.get(src, ()) if later and si <= k < max(later))
        if changed:
            raise FormatError(f"{where}: its source {src} changes in step {changed[0]}, before the product is read")


def validate(ir: ControllerIR) -> None:
    """Structural checks: every referenced register exists; each register is written at most once
    per *step* (reads of a step's own destinations see the old value: a parallel assignment);
    accumulators, left shifts and align shifts fit int64; registers are at most 63 bits."""
    names = ir._index
    for si, step in enumerate(ir.steps):
        for op in step.ops:
            if isinstance(op, Node) and any(t.coef_reg and t.coef_reg not in names for t in op.terms):
                raise FormatError(f"IR step {si}: node {op.dst} reads an unknown coefficient register")
    _validate_coefs(ir)
    for si, step in enumerate(ir.steps):
        step_writes: list[str] = []
        for op in step.ops:
            if isinstance(op, Node):
                for t in op.terms:
                    if t.src not in names:
                        raise FormatError(f"IR step {si}: node {op.dst} reads unknown register {t.src!r}")
                if op.dst not in names:
                    raise FormatError(f"IR step {si}: unknown destination {op.dst!r}")
                if op.when and op.when not in names:
                    raise FormatError(f"IR step {si}: unknown flag {op.when!r}")
                if op.acc_bits > 64:
                    raise FormatError(f"IR node {op.dst}: accumulator of {op.acc_bits} bits exceeds 64")
                # before the bound: a negative align would make the bound's shift raise ValueError
                if not -62 <= op.shift <= 62 or any(not 0 <= t.align <= 62 for t in op.terms):
                    raise FormatError(f"IR node {op.dst}: shift {op.shift} / align outside -62..62")
                bound = magnitude_bound((ir.coef_bound(t), ir.source_max_abs(t.src), t.align) for t in op.terms)
                if bound > (1 << ACC_MAGNITUDE_LIMIT_BITS):
                    raise FormatError(f"IR node {op.dst}: |acc| can reach 2^{bound.bit_length()}, over 2^{ACC_MAGNITUDE_LIMIT_BITS}")
                if op.shift < 0 and (bound << -op.shift) > (1 << ACC_MAGNITUDE_LIMIT_BITS):
                    raise FormatError(f"IR node {op.dst}: left shift by {-op.shift} overflows the 64-bit accumulator")
                if ir.reg(op.dst).fmt.word_bits > 63:
                    raise FormatError(f"IR register {op.dst}: {ir.reg(op.dst).fmt.word_bits} bits; at most 63 are supported")
            else:
                for n in (op.flag, op.trigger, op.prev_sign):
                    if n not in names:
                        raise FormatError(f"IR step {si}: reset test uses unknown register {n!r}")
            step_writes += op.writes
        if len(set(step_writes)) != len(step_writes):
            raise FormatError(f"IR step {si}: a register is written twice in one step")
    if ir.raw_input not in names or ir.output not in names:
        raise FormatError("IR: raw input or output register missing")
    for r in ir.registers:
        if r.clamp:
            if not (0 < r.clamp <= r.fmt.max_int and -r.clamp >= r.fmt.min_int):
                raise FormatError(f"IR register {r.name}: clamp {r.clamp} outside its format {r.fmt.q()}")
            if any(n.dst == r.name and n.overflow is not Overflow.SATURATE for n in ir.nodes):
                raise FormatError(f"IR register {r.name}: a clamped register is written by a wrapping node")
    _validate_products(ir)


# ---------------------------------------------------------------------------------------------
# JSON round trip
# ---------------------------------------------------------------------------------------------

def _fmt(f: QFormat | None):
    return None if f is None else f.to_dict()


def _term_dict(t: Term, version: int) -> dict:
    d = {"coef": t.coef, "coef_fmt": _fmt(t.coef_fmt), "src": t.src, "align": t.align, "coef_real": t.coef_real.hex()}
    if version >= 3:              # every key of a version on every record; a version-2 IR keeps its exact JSON
        d["coef_reg"] = t.coef_reg
    return d


def _register_dict(r: Register, version: int) -> dict:
    d = {"name": r.name, "fmt": _fmt(r.fmt), "role": r.role, "block": r.block, "bound": float(r.bound).hex(),
         "can_saturate": r.can_saturate, "init": r.init, "clamp": r.clamp}
    if version >= 3:
        d.update(code_min=r.code_min, code_max=r.code_max)
    return d


def to_dict(ir: ControllerIR) -> dict:
    def op_dict(op):
        if isinstance(op, Node):
            return {"kind": "node", "dst": op.dst, "label": op.label, "when": op.when,
                    "acc_frac": op.acc_frac, "acc_bits": op.acc_bits, "shift": op.shift,
                    "rounding": op.rounding.value, "overflow": op.overflow.value,
                    "terms": [_term_dict(t, ir.version) for t in op.terms]}
        return {"kind": "reset_test", "flag": op.flag, "trigger": op.trigger, "prev_sign": op.prev_sign,
                "zero_test": op.zero_test, "zeno_guard": op.zeno_guard, "label": op.label}

    return {
        "version": ir.version, "name": ir.name, "fs_hz": ir.fs_hz.hex(), "method": ir.method,
        "raw_input": ir.raw_input, "output": ir.output, "meta": [list(kv) for kv in ir.meta],
        "registers": [_register_dict(r, ir.version) for r in ir.registers],
        "blocks": [{"name": b.name, "role": b.role, "is_reset": b.is_reset, "states": list(b.states),
                    "input": b.input, "output": b.output, "gamma": float(b.gamma).hex(), "gamma_int": b.gamma_int,
                    "gamma_fmt": _fmt(b.gamma_fmt), "trigger": b.trigger,
                    "shaping_states": list(b.shaping_states), "flag": b.flag} for b in ir.blocks],
        "steps": [{"label": s.label, "ops": [op_dict(op) for op in s.ops]} for s in ir.steps],
    }


def to_json(ir: ControllerIR) -> str:
    """The IR as canonical JSON text (sorted keys); read back with :func:`resetfx.fixedpoint.ir_load.from_json`."""
    return json.dumps(to_dict(ir), indent=1, sort_keys=True)


# ---------------------------------------------------------------------------------------------
# Canonical text form
# ---------------------------------------------------------------------------------------------

def to_text(ir: ControllerIR) -> str:
    """The canonical text form: header, registers (Q and LabVIEW formats, bounds; ``SAT`` or
    ``WRAP`` on a register that can exceed its format, after what its node then does) and the
    schedule, one :attr:`Node.formula` per line.

    Parameters
    ----------
    ir : ControllerIR
        The quantised controller.

    Returns
    -------
    str
        The text, newline-terminated; a pure function of the IR (golden tests compare it).
    """
    wrapping = ir.wrapping_registers
    lines = [f"controller {ir.name}  (IR v{ir.version}, fs = {ir.fs_hz:g} Hz, {ir.method}, "
             f"latency {ir.latency_cycles} cycles)"]
    for k, v in ir.meta:
        lines.append(f"  meta {k} = {v}")
    lines.append("registers:")
    for r in ir.registers:
        extra = f" bound={r.bound:.9g}" if r.bound else ""
        extra += f" clamp=+-{r.clamp}" if r.clamp else ""
        extra += (" WRAP" if r.name in wrapping else " SAT") if r.can_saturate else ""
        extra += f" init={r.init} codes={r.code_min}..{r.code_max}" if r.role == "coef" else ""
        lines.append(f"  {r.name:<14} {r.role:<9} {r.fmt.q():<10} {r.fmt.labview():<12}{extra}")
    lines.append("schedule:")
    for si, s in enumerate(ir.steps):
        lines.append(f"  cycle {si}: {s.label}")
        for op in s.ops:
            if isinstance(op, Node):
                lines.append(f"    {op.formula}   [acc {op.acc_bits}b frac {op.acc_frac}]")
            else:
                lines.append(f"    {op.flag}, {op.prev_sign} = reset_test({op.trigger}, {op.prev_sign}, {op.flag};"
                             f" zero={int(op.zero_test)} zeno={int(op.zeno_guard)})")
    return "\n".join(lines) + "\n"
