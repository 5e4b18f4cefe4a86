"""The float64 controller in the loop: the adapter that lets the loop kernel run a
:class:`resetfx.model.discretise.DiscreteController` with the arithmetic of
:class:`resetfx.model.discretise.FloatController`, for float-versus-fixed comparisons.

Owns :class:`FloatLoopController` (its DAC rounding, input saturation, latency and reset law),
:func:`_as_controller` (what the kernel accepts as a controller), the flat-array layout of a float
controller (:func:`_flatten_float`) and its compiled sample (:func:`_float_ctrl_step`), which the
generic kernel (:mod:`resetfx.emulation.kernel`) calls; and :func:`run_float`, the same compiled
sample over a whole signal (the float reference of the word-length search, bit for bit
``FloatController.run``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np
from numba import njit

from resetfx.core.errors import SpecError
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.model import reset_law
from resetfx.model.discretise import DiscreteController


@dataclass(frozen=True)
class FloatLoopController:
    """A float64 discrete controller in the loop (the arithmetic of ``discretise.FloatController``).

    ``dac_rounding``: ``"half_up"`` rounds the output to an integer code like the IR's DAC node,
    ``"none"`` keeps it real (only saturated).  ``input_bits`` saturates the error like the IR's
    input node.  ``latency_ticks`` None = what the IR builder would give this controller.
    ``zero_test``/``zeno_guard``: the reset law (``reset_law.reset_fires``); set them to the IR's
    (``compare.reset_law``) when this controller is the float reference of an IR.
    """

    dc: DiscreteController
    dac_rounding: str = "half_up"
    input_bits: int = 16
    latency_ticks: int | None = None
    zero_test: bool = True
    zeno_guard: bool = True

    def __post_init__(self):
        if not isinstance(self.dc, DiscreteController):
            raise SpecError("controller", f"expected a DiscreteController, got {type(self.dc).__name__}",
                            "a resetfx.model.discretise.DiscreteController")
        if self.dac_rounding not in ("half_up", "none"):
            raise SpecError("controller.dac_rounding", f"unknown {self.dac_rounding!r}", "half_up, none")
        for name in ("zero_test", "zeno_guard"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise SpecError(f"controller.{name}", f"{getattr(self, name)!r} is not a boolean", "true or false")

    @property
    def latency_cycles(self) -> int:
        """Tick of the DAC write: ``latency_ticks``, else the IR builder's count (input, one per block,
        the reset test, the gamma scaling and the shaping filter of each reset element, DAC)."""
        if self.latency_ticks is not None:
            return int(self.latency_ticks)
        n = 2  # input + DAC
        for b in self.dc.blocks:
            n += 1
            if b.is_reset:
                n += 1 + (1 if b.gamma != 1.0 and b.ss.order else 0) + (1 if b.shaping is not None else 0)
        return n


Controllerish = Union[ControllerIR, FloatLoopController, DiscreteController]


def _as_controller(c) -> ControllerIR | FloatLoopController:
    if isinstance(c, (ControllerIR, FloatLoopController)):
        return c
    if isinstance(c, DiscreteController):
        return FloatLoopController(c)
    raise SpecError("controller", f"expected a ControllerIR, FloatLoopController or DiscreteController, got "
                    f"{type(c).__name__}", "ControllerIR (fixed point) or DiscreteController (float64)")


_FI_HEAD = 3
_FI_STRIDE = 10


def _flatten_float(dc: DiscreteController, zero_test: bool = True, zeno_guard: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Float controller as (int layout, float coefficients) for the kernel.

    fi = [n_blocks, total states, total shaping states, then per block:
          n, x_off, coef_off, is_reset, has_shaping, s_n, xs_off, s_coef_off, zero_test, zeno_guard]
    per block coefficients: A (n*n, row major), B (n), C (n), D, gamma; shaping: A, B, C, D.
    The reset-law switches are per block, like the IR's reset tests.
    """
    fi = [len(dc.blocks), 0, 0]
    fc: list[float] = []
    x_off = xs_off = 0
    for b in dc.blocks:
        A, B, C, D = b.ss.matrices()
        n = b.ss.order
        co = len(fc)
        fc += list(A.reshape(-1)) + list(B.reshape(-1)) + list(C.reshape(-1)) + [float(D[0, 0]), float(b.gamma)]
        has_s, sn, sco = 0, 0, 0
        if b.is_reset and b.shaping is not None:
            As, Bs, Cs, Ds = b.shaping.matrices()
            has_s, sn, sco = 1, b.shaping.order, len(fc)
            fc += list(As.reshape(-1)) + list(Bs.reshape(-1)) + list(Cs.reshape(-1)) + [float(Ds[0, 0])]
        fi += [n, x_off, co, int(b.is_reset), has_s, sn, xs_off, sco, int(zero_test), int(zeno_guard)]
        x_off += n
        xs_off += sn
    fi[1], fi[2] = x_off, xs_off
    return np.array(fi, dtype=np.int64), np.array(fc, dtype=np.float64)


# The float reset law, compiled from its single definition in resetfx.model.reset_law (module globals,
# not closures, for numba's on-disk cache; see resetfx.emulation.emulate).
_trigger_sign_nb = njit(cache=True, inline="always")(reset_law.trigger_sign)
_reset_fires_nb = njit(cache=True, inline="always")(reset_law.reset_fires)


@njit(cache=True, inline="always")
def _ss_step(fc, co, n, x, xo, u, tmp):
    """One step of the discrete state space stored at ``fc[co:]`` (A row-major, B, C, D) with state
    ``x[xo:xo + n]``: returns y = C x + D u and updates x <- A x + B u (the shaping filter and every
    block use it; the operation order is the float reference's, so results are bit-identical)."""
    y = 0.0
    for j in range(n):
        y += fc[co + n * n + n + j] * x[xo + j]
    y += fc[co + n * n + 2 * n] * u
    for j in range(n):
        acc = 0.0
        for m in range(n):
            acc += fc[co + j * n + m] * x[xo + m]
        tmp[j] = acc + fc[co + n * n + j] * u
    for j in range(n):
        x[xo + j] = tmp[j]
    return y


@njit(cache=True, inline="always")
def _float_block(b, u, fi, fc, x, xs, psign, preset, tmp):
    """Block ``b`` of the float64 controller at one sample, input ``u``: returns (its output, 1 if
    it reset else 0).  The one definition of a block's sample, for the loop kernel
    (:func:`_float_ctrl_step`) and the stand-alone run (:func:`run_float`)."""
    base = _FI_HEAD + _FI_STRIDE * b
    n = fi[base]
    xo = fi[base + 1]
    co = fi[base + 2]
    fired_n = 0
    if fi[base + 3] == 1:
        trig = u
        if fi[base + 4] == 1:
            sn = fi[base + 5]
            so = fi[base + 6]
            sc = fi[base + 7]
            trig = _ss_step(fc, sc, sn, xs, so, u, tmp)
        sgn = _trigger_sign_nb(trig)
        fired = _reset_fires_nb(sgn, psign[b], preset[b] != 0, fi[base + 8] == 1, fi[base + 9] == 1)
        psign[b] = sgn
        preset[b] = 1 if fired else 0
        if fired:
            g = fc[co + n * n + 2 * n + 1]
            for j in range(n):
                x[xo + j] = g * x[xo + j]
            fired_n = 1
    return _ss_step(fc, co, n, x, xo, u, tmp), fired_n


@njit(cache=True)
def _float_ctrl_step(e, fi, fc, x, xs, psign, preset, tmp):
    """One sample of the float64 controller; returns (output, resets fired)."""
    u = e
    fired_n = 0
    for b in range(fi[0]):
        u, fired = _float_block(b, u, fi, fc, x, xs, psign, preset, tmp)
        fired_n += fired
    return u, fired_n


@njit(cache=True)
def _float_ctrl_rest(fi):
    """The state of the float64 controller flattened as ``fi`` at rest, as :func:`_float_ctrl_step`
    takes it: block states, shaping states, previous trigger signs, previous reset flags, scratch."""
    nb = fi[0]
    return (np.zeros(max(fi[1], 1)), np.zeros(max(fi[2], 1)), np.zeros(max(nb, 1), dtype=np.int64),
            np.zeros(max(nb, 1), dtype=np.int64), np.zeros(max(fi[1], fi[2], 1) + 1))


@njit(cache=True)
def _float_ctrl_run(e, fi, fc, out, resets):
    """The float64 controller over a whole input signal from rest: ``out[k]`` its output at sample
    ``k``, ``resets[k, b]`` 1 where block ``b`` reset."""
    nb = fi[0]
    x, xs, psign, preset, tmp = _float_ctrl_rest(fi)
    for k in range(e.shape[0]):
        u = e[k]
        for b in range(nb):
            u, fired = _float_block(b, u, fi, fc, x, xs, psign, preset, tmp)
            resets[k, b] = fired
        out[k] = u


def run_float(dc: DiscreteController, e, zero_test: bool = True, zeno_guard: bool = True
              ) -> tuple[np.ndarray, np.ndarray]:
    """The float64 controller ``dc`` over the input ``e`` (from rest), compiled: the outputs and
    reset events of :meth:`resetfx.model.discretise.FloatController.run`, bit for bit (the same
    operations in the same order; tests/emulation/test_float_run.py compares them), in about a
    hundredth of the time (the word-length search runs it on every design).

    Parameters
    ----------
    dc : DiscreteController
        The discrete controller.
    e : array_like
        Input samples (error counts).
    zero_test, zeno_guard : bool
        The reset law (:func:`resetfx.model.reset_law.reset_fires`).

    Returns
    -------
    tuple of numpy.ndarray
        Outputs (float64, one per sample) and a (samples, blocks) bool array of reset events.
    """
    if not isinstance(dc, DiscreteController):
        raise SpecError("controller", f"expected a DiscreteController, got {type(dc).__name__}",
                        "a resetfx.model.discretise.DiscreteController")
    for name, v in (("zero_test", zero_test), ("zeno_guard", zeno_guard)):
        if not isinstance(v, (bool, np.bool_)):
            raise SpecError(f"controller.{name}", f"{v!r} is not a boolean", "true or false")
    e = np.ascontiguousarray(e, dtype=np.float64)
    if e.ndim != 1:
        raise SpecError("controller.input", f"expected one signal (1-D), got shape {e.shape}", "a 1-D array")
    fi, fc = _flatten_float(dc, bool(zero_test), bool(zeno_guard))
    out = np.empty(e.shape[0])
    resets = np.zeros((e.shape[0], len(dc.blocks)), dtype=np.int64)
    _float_ctrl_run(e, fi, fc, out, resets)
    return out, resets.astype(bool)
