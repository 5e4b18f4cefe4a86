"""Text vector files for the portable self-checking testbenches (Verilog ``$readmemh``, VHDL ``textio``).

Owns the one format both testbench languages read, and producing it from the emulator:

* one line per control sample, the sample's fields packed MSB first into one hexadecimal word with
  no separators: ``error_counts`` (the stimulus, 32-bit two's complement), then the expected
  ``dac_code``, then every register that persists between samples (``ir.state_registers``, in IR
  order), each value after the sample;
* a design with run-time gains adds, per coefficient register, the gain writes due before the
  sample: their number ``<gain>_wr_n`` and the codes ``<gain>_wr_0`` .. in order, refused codes
  included (the column layout is :mod:`resetfx.codegen.tb_layout`'s; the expected values are the
  emulator's under the same writes);
* every field is its register's two's-complement (or unsigned) bit pattern, zero-extended on the
  left to a whole number of hex digits (``digits = ceil(width / 4)``), so a field starts on a digit
  boundary and a reader slices it by digit position;
* lines that start with ``//`` are comments (``$readmemh`` skips them; the VHDL reader skips any
  line whose first character is ``/``).  The header names the columns with their widths and digit
  offsets, the IR digest, the number of samples and the expected latency.

The expected values are the emulator's (:func:`resetfx.emulation.emulate.run_controller`), so a
testbench reading this file checks the HDL against the IR's one definition of the arithmetic.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from resetfx.codegen.tb_layout import MAX_SLOTS, column_spec
from resetfx.core import budget
from resetfx.core.errors import SpecError
from resetfx.emulation import emulate
from resetfx.emulation.gain_writes import gain_writes as gain_writes_of
from resetfx.fixedpoint.ir import ControllerIR

__all__ = ["VectorColumn", "VectorFile", "vector_columns", "vector_file", "gain_write_slots", "parse_vector_line",
           "MAX_VECTOR_SAMPLES"]

#: The most samples one vector file may hold (a text line per sample; 2e6 lines is ~60 MB).
MAX_VECTOR_SAMPLES = 2_000_000


@dataclass(frozen=True)
class VectorColumn:
    """One field of a vector line: ``name`` (``error_counts``, ``dac_code`` or a register),
    ``width`` bits, ``signed``, and its place on the line (``digit_offset`` hex digits from the left,
    ``digits`` long)."""

    name: str
    width: int
    signed: bool
    digit_offset: int
    digits: int

    @property
    def padded_bits(self) -> int:
        """Bits the field occupies on the line (``4 * digits``)."""
        return 4 * self.digits


@dataclass(frozen=True)
class VectorFile:
    """A vector file as data: its columns, sample count, expected latency (clock cycles) and text."""

    columns: tuple[VectorColumn, ...]
    n_samples: int
    latency_cycles: int
    ir_digest: str
    text: str
    n_gain_writes: int = 0

    @property
    def line_digits(self) -> int:
        """Hex digits per sample line."""
        return sum(c.digits for c in self.columns)

    @property
    def line_bits(self) -> int:
        """Bits per sample line (``4 * line_digits``): the testbench's vector word width."""
        return 4 * self.line_digits

    def column(self, name: str) -> VectorColumn:
        """The column called ``name``."""
        for c in self.columns:
            if c.name == name:
                return c
        raise KeyError(name)


def vector_columns(ir: ControllerIR, slots: int = 1) -> tuple[VectorColumn, ...]:
    """The fields of a vector line for ``ir``, left to right (:func:`resetfx.codegen.tb_layout.column_spec`):
    the stimulus, the DAC code, every persisting register in IR order, then (run-time gains) each
    coefficient register's write count and ``slots`` write codes."""
    cols, offset = [], 0
    for name, width, signed in column_spec(ir, slots):
        digits = -(-width // 4)
        cols.append(VectorColumn(name, width, signed, offset, digits))
        offset += digits
    return tuple(cols)


def _writes_by_sample(writes) -> dict[tuple[str, int], list[int]]:
    by: dict[tuple[str, int], list[int]] = {}
    for k, name, code in writes.writes:
        by.setdefault((name, k), []).append(code)
    return by


def gain_write_slots(ir: ControllerIR, writes) -> int:
    """The write slots per gain a vector line needs for the schedule ``writes`` (a
    :class:`~resetfx.emulation.gain_writes.GainWrites`): the most writes to one gain before one
    sample, at least 1.

    Raises
    ------
    SpecError
        More than :data:`resetfx.codegen.tb_layout.MAX_SLOTS`.
    """
    slots = max([1, *(len(v) for v in _writes_by_sample(writes).values())])
    if slots > MAX_SLOTS:
        raise SpecError("gain_writes", f"{slots} writes to one gain before one sample", f"at most {MAX_SLOTS}")
    return slots


def _write_series(ir: ControllerIR, writes, n: int, slots: int) -> list[np.ndarray]:
    """The gain-write columns (count, then ``slots`` codes, per coefficient register)."""
    by = _writes_by_sample(writes)
    series = []
    for r in ir.coef_registers:
        count = np.zeros(n, dtype=np.int64)
        codes = np.zeros((slots, n), dtype=np.int64)
        for (name, k), v in by.items():
            if name == r.name:
                count[k] = len(v)
                codes[: len(v), k] = v
        series += [count, *codes]
    return series


def _hex_field(values: np.ndarray, col: VectorColumn) -> np.ndarray:
    """The column's values as zero-padded hex strings of its bit pattern (two's complement)."""
    mask = (1 << col.width) - 1
    return np.array([format(int(v) & mask, f"0{col.digits}x") for v in values.tolist()], dtype=object)


def vector_file(ir: ControllerIR, errors, *, family: str = "", gain_writes=None, slots: int | None = None) -> VectorFile:
    """Run the emulator on ``errors`` (int error counts) and return the vector file of the run.

    Parameters
    ----------
    ir : ControllerIR
        The quantised controller (its registers start at their initial values).
    errors : array_like of int
        Encoder-count error per sample, within the IR's raw input format.
    family : str
        A word for the header naming the input family (printable text only).
    gain_writes : optional
        Run-time gain writes (any schedule :func:`resetfx.emulation.gain_writes.gain_writes` reads):
        the emulator applies them and the lines carry them for the testbench to drive.
    slots : int, optional
        Write slots per gain and line (default :func:`gain_write_slots`, the fewest that hold the
        schedule); more let one testbench read the files of several schedules.

    Returns
    -------
    VectorFile
        Columns, counts and the text, a pure function of ``ir`` and ``errors``.

    Raises
    ------
    SpecError
        Empty or too-long inputs, or inputs the emulator refuses.
    """
    arr = np.asarray(errors)
    if arr.ndim != 1 or arr.size == 0:
        raise SpecError("vectors", f"need a non-empty 1-D sequence, got shape {arr.shape}", "1-D int32 error counts")
    budget.check_count("vectors", int(arr.size), MAX_VECTOR_SAMPLES)
    writes = gain_writes_of(ir, gain_writes, int(arr.size))
    trace = emulate.run_controller(ir, arr, record_states=True, gain_writes=writes)     # validates the inputs
    need = gain_write_slots(ir, writes)
    slots = need if slots is None else slots
    if isinstance(slots, bool) or not isinstance(slots, int) or not need <= slots <= MAX_SLOTS:
        raise SpecError("slots", f"{slots!r} write slots for a schedule that needs {need}", f"{need}..{MAX_SLOTS}")
    write_series = _write_series(ir, writes, int(arr.size), slots)
    cols = vector_columns(ir, slots)
    series = [arr.astype(np.int64), trace.dac.astype(np.int64)]
    series += [trace.states[:, j].astype(np.int64) for j in range(trace.states.shape[1])]
    series += write_series
    fields = [_hex_field(s, c) for s, c in zip(series, cols)]
    lines = [f"// resetfx test vectors: IR {ir.digest()}, {arr.size} samples, latency {ir.latency_cycles} cycles"
             + (f", {writes.n_writes} gain writes" if ir.coef_registers else "")
             + (f", family {''.join(ch if ch.isprintable() else ' ' for ch in family)}" if family else ""),
             "// one line per sample, fields MSB first, each zero-extended to whole hex digits:",
             *(f"//   {c.name}: {c.width} bits {'signed' if c.signed else 'unsigned'}, digits "
               f"{c.digit_offset} .. {c.digit_offset + c.digits - 1}" for c in cols)]
    body = ["".join(parts) for parts in zip(*fields)]
    text = "\n".join(lines + body) + "\n"
    return VectorFile(cols, int(arr.size), ir.latency_cycles, ir.digest(), text, writes.n_writes)


def parse_vector_line(line: str, columns: tuple[VectorColumn, ...]) -> dict[str, int]:
    """One sample line back to integers (signed fields sign-extended): the reader the tests use to
    check the format against the emulator independently of any HDL."""
    out = {}
    for c in columns:
        raw = int(line[c.digit_offset:c.digit_offset + c.digits], 16)
        if raw >> c.width:
            raise SpecError("vector line", f"field {c.name} has bits above its width {c.width}", "zero padding")
        out[c.name] = raw - (1 << c.width) if c.signed and raw >> (c.width - 1) else raw
    return out
