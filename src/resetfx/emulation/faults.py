"""Faults a real positioning stage sees, injected into the cycle-accurate closed loop.

This module owns *what a fault is* (plain frozen data, validated) and its encoding into the small
integer tables the loop kernel's building blocks (:mod:`resetfx.emulation.loop_blocks`) read.  The
faults act inside the compiled loop, sample by sample, with no per-sample Python.  Samples are loop
periods ``k`` (``t = k / rate``) of the run, counted from 0.

=====================  =======================================================================
:class:`EncoderGlitch`  a lost or extra quadrature edge: from sample ``sample`` on, the latched
                        encoder count is off by ``counts`` (persistently: the FPGA's position
                        counter never learns about the missed edge).  ``counts=-1`` is a missed
                        edge while moving forward, ``+1`` an extra one (a noise spike on A/B).
                        Several glitches add up.
:class:`StuckDac`       the DAC holds its last code: for ``start <= k < stop`` the plant receives
                        the code the DAC output in sample ``start - 1`` (the initial output code
                        if ``start == 0``) whatever the controller writes.
:class:`ActuatorSaturation`  the DAC output is forced to full scale, ``+`` (``sign=+1``, code
                        ``dac_max``) or ``-`` (``sign=-1``, ``dac_min``), for ``start <= k < stop``
                        (an amplifier driven into its rail, a shorted output stage).
=====================  =======================================================================

The controller never sees a DAC fault directly: it keeps computing its code from the error it is
given (the trace records both the code it commanded, ``Trace.dac_command``, and the one the DAC
put out, ``Trace.dac``).  An encoder glitch changes the error it is given.  In every case the
controller itself runs unchanged, so its DAC codes and states under a fault are a function of the
error counts it saw: the generated C fed the same counts reproduces them bit for bit (see
``tests/emulation/test_faults.py``).  What the controller *does* in each case is measured in
``docs/faults.md``.

A user-supplied reference (``Scenario.reference_m``) with NaN or infinite values is a fault of the
input data, rejected before any simulation runs (:class:`resetfx.core.errors.SpecError` naming the
offending element, e.g. ``scenario.reference_m[123]: not finite``).

Kernel encoding (:meth:`Faults.kernel_tables`):

* ``glitches``: int64 ``(n_glitches, 2)`` rows ``(sample, counts)``, sorted by sample;
* ``windows``: int64 ``(n_windows, 3)`` rows ``(start, stop, mode)``, sorted, non-overlapping;
  ``mode`` :data:`DAC_HOLD` (stuck), :data:`DAC_FORCE_MAX` or :data:`DAC_FORCE_MIN`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from resetfx.core.errors import SpecError

#: DAC window modes of the kernel table.
DAC_HOLD, DAC_FORCE_MAX, DAC_FORCE_MIN = 0, 1, 2


def _sample_index(field: str, value, allow_none: bool = False) -> int | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise SpecError(field, f"must be a sample index (integer), got {value!r}", "an integer >= 0")
    if value < 0:
        raise SpecError(field, f"must be >= 0, got {value!r}", "an integer >= 0")
    return int(value)


@dataclass(frozen=True)
class EncoderGlitch:
    """The encoder count is off by ``counts`` from loop sample ``sample`` on (a lost/extra edge)."""

    sample: int
    counts: int = -1

    def __post_init__(self):
        _sample_index("faults.encoder_glitches.sample", self.sample)
        c = self.counts
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c == 0 or abs(c) > 1 << 20:
            raise SpecError("faults.encoder_glitches.counts", f"must be a nonzero integer, got {c!r}",
                            "-1 (missed edge), +1 (extra edge), or another nonzero count")
        object.__setattr__(self, "sample", int(self.sample))
        object.__setattr__(self, "counts", int(c))


@dataclass(frozen=True)
class StuckDac:
    """The DAC output holds its last code for samples ``start <= k < stop`` (``stop=None``: to the end)."""

    start: int
    stop: int | None = None

    def __post_init__(self):
        _window(self, "faults.stuck_dac")


@dataclass(frozen=True)
class ActuatorSaturation:
    """The DAC output is forced to ``+`` (``sign=+1``) or ``-`` (``sign=-1``) full scale for
    samples ``start <= k < stop`` (``stop=None``: to the end)."""

    start: int
    stop: int | None = None
    sign: int = 1

    def __post_init__(self):
        _window(self, "faults.saturation")
        if isinstance(self.sign, bool) or self.sign not in (1, -1):
            raise SpecError("faults.saturation.sign", f"must be +1 or -1, got {self.sign!r}", "+1, -1")
        object.__setattr__(self, "sign", int(self.sign))


def _window(w, field: str):
    a = _sample_index(f"{field}.start", w.start)
    b = _sample_index(f"{field}.stop", w.stop, allow_none=True)
    if b is not None and b <= a:
        raise SpecError(f"{field}.stop", f"stop {b} must exceed start {a}", "stop > start (samples [start, stop))")
    object.__setattr__(w, "start", a)
    object.__setattr__(w, "stop", b)


def _as_tuple(field: str, value, cls) -> tuple:
    if value is None:
        return ()
    if isinstance(value, cls):
        value = (value,)
    try:
        items = tuple(value)
    except TypeError:
        raise SpecError(field, f"expected a sequence of {cls.__name__}, got {type(value).__name__}",
                        f"a tuple of resetfx.emulation.faults.{cls.__name__}") from None
    out = []
    for i, it in enumerate(items):
        if isinstance(it, cls):
            out.append(it)
        elif isinstance(it, dict):
            try:
                out.append(cls(**it))
            except TypeError as exc:
                raise SpecError(f"{field}[{i}]", str(exc), f"the fields of {cls.__name__}") from None
        elif isinstance(it, (tuple, list)):
            try:
                out.append(cls(*it))
            except TypeError as exc:
                raise SpecError(f"{field}[{i}]", str(exc), f"the fields of {cls.__name__}") from None
        else:
            raise SpecError(f"{field}[{i}]", f"expected {cls.__name__}, got {type(it).__name__}",
                            f"resetfx.emulation.faults.{cls.__name__}")
    return tuple(out)


@dataclass(frozen=True)
class Faults:
    """The faults of one simulation (all optional; an empty :class:`Faults` changes nothing).

    Examples
    --------
    >>> f = Faults(encoder_glitches=(EncoderGlitch(4000, -1),), stuck_dac=(StuckDac(8000, 8400),))
    >>> bool(f), f.kernel_tables(20000)[1].tolist()
    (True, [[8000, 8400, 0]])
    >>> bool(Faults())
    False
    """

    encoder_glitches: tuple[EncoderGlitch, ...] = ()
    stuck_dac: tuple[StuckDac, ...] = ()
    saturation: tuple[ActuatorSaturation, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "encoder_glitches",
                           _as_tuple("faults.encoder_glitches", self.encoder_glitches, EncoderGlitch))
        object.__setattr__(self, "stuck_dac", _as_tuple("faults.stuck_dac", self.stuck_dac, StuckDac))
        object.__setattr__(self, "saturation", _as_tuple("faults.saturation", self.saturation, ActuatorSaturation))
        # a DAC output cannot be stuck and forced at once: windows must not overlap
        wins = sorted(self._windows(), key=lambda w: w[0])
        for (a0, b0, _, n0), (a1, _, _, n1) in zip(wins, wins[1:]):
            if b0 is None or a1 < b0:
                raise SpecError(n1, f"DAC fault window starting at sample {a1} overlaps {n0} "
                                f"[{a0}, {'end' if b0 is None else b0})", "non-overlapping DAC fault windows")

    def __bool__(self) -> bool:
        return bool(self.encoder_glitches or self.stuck_dac or self.saturation)

    def _windows(self):
        out = []
        for i, w in enumerate(self.stuck_dac):
            out.append((w.start, w.stop, DAC_HOLD, f"faults.stuck_dac[{i}]"))
        for i, w in enumerate(self.saturation):
            out.append((w.start, w.stop, DAC_FORCE_MAX if w.sign > 0 else DAC_FORCE_MIN, f"faults.saturation[{i}]"))
        return out

    def kernel_tables(self, n_samples: int, field: str = "scenario.faults") -> tuple[np.ndarray, np.ndarray]:
        """``(glitches (g, 2), windows (w, 3))`` int64 tables for a run of ``n_samples`` samples.

        A fault that starts at or after the end of the run is refused (it would silently do
        nothing); a window's ``stop`` past the end (or None) is clipped to the run.
        """
        n = int(n_samples)
        gl = []
        for i, g in enumerate(self.encoder_glitches):
            if g.sample >= n:
                raise SpecError(f"{field}.encoder_glitches[{i}].sample",
                                f"sample {g.sample} is beyond the run of {n} samples", f"0..{n - 1}")
            gl.append((g.sample, g.counts))
        gl.sort(key=lambda r: r[0])
        wins = []
        for a, b, mode, name in self._windows():
            if a >= n:
                raise SpecError(f"{field}.{name[len('faults.'):]}.start", f"sample {a} is beyond the run of {n} samples",
                                f"0..{n - 1}")
            wins.append((a, n if b is None else min(b, n), mode))
        wins.sort(key=lambda r: r[0])
        return (np.array(gl, dtype=np.int64).reshape(-1, 2), np.array(wins, dtype=np.int64).reshape(-1, 3))


NO_FAULTS = Faults()


def as_faults(value, field: str = "scenario.faults") -> Faults:
    """``None`` -> :data:`NO_FAULTS`; a :class:`Faults` unchanged; a dict of its fields -> Faults."""
    if value is None:
        return NO_FAULTS
    if isinstance(value, Faults):
        return value
    if isinstance(value, dict):
        unknown = set(value) - {"encoder_glitches", "stuck_dac", "saturation"}
        if unknown:
            raise SpecError(f"{field}.{sorted(unknown)[0]}", "unknown fault kind", "encoder_glitches, stuck_dac, saturation")
        return Faults(**value)
    raise SpecError(field, f"expected resetfx.emulation.faults.Faults, got {type(value).__name__}", "a Faults or None")


def check_reference(values, field: str = "scenario.reference_m") -> np.ndarray:
    """A user-supplied reference (metres, one value per loop sample) as a float64 array.

    Raises :class:`SpecError` naming the first bad element: ``scenario.reference_m[123]: not
    finite (nan)``; also for an empty or non-numeric sequence.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise SpecError(field, "must be a sequence of numbers (metres)", "finite floats, one per loop sample") from None
    if arr.ndim != 1 or arr.size == 0:
        raise SpecError(field, f"must be a non-empty 1-D sequence, got shape {arr.shape}", "finite floats, one per loop sample")
    bad = ~np.isfinite(arr)
    if bad.any():
        k = int(np.argmax(bad))
        raise SpecError(f"{field}[{k}]", f"not finite ({arr[k]!r}); {int(bad.sum())} non-finite value(s) in total",
                        "finite values in metres")
    return arr
