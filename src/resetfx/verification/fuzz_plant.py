"""Fuzz plants: the stage a fuzz design's controller is closed around, and the closed-loop check.

Owns *what a fuzz plant is* (:class:`PlantDraw`, plain frozen data with a lossless JSON form), how
one is drawn (:func:`random_plant`) and the check of :func:`closed_loop_check`:

* kinds: the paper's stage, a single integrator ``k/s``, a free mass ``1/(m s^2)``, a damped mass
  ``1/(m s^2 + c s)`` and a mass with a lightly damped mode (``1/(m s^2) + r/(s^2 + 2 zeta w s + w^2)``,
  w in 300 Hz .. 3 kHz, zeta 0.005 .. 0.1), each with an input delay of 0 .. 2.5 loop periods; gains
  such that |P| at 100 Hz is the paper stage's (DAC codes -> encoder counts);
* the check runs the closed loop (a 10 um sine with sensor noise) with the compiled generic kernel,
  and its first :data:`PYTHON_LOOP_SAMPLES` samples with the plain-Python loop of
  :mod:`resetfx.emulation.reference_loop`; counts and DAC codes must agree bit for bit.  The loop's
  error trace then joins the design's input, so the C and Verilog targets see the controller's
  inputs in a closed loop with that plant (a random controller need not stabilise it: a diverging
  loop saturates the DAC, which is a valid input too).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.emulation import batch, signals
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.reference_loop import reference_closed_loop
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.model.paper import PAPER_PLANT_DEN
from resetfx.model.plant import PlantSpec

PLANT_KINDS = ("paper", "integrator", "free_mass", "damped_mass", "mass_mode")
#: Parameters of each kind (the delay, in loop periods, is common to all).
PLANT_PARAMS = {"paper": ("delay_periods",), "integrator": ("k", "delay_periods"),
                "free_mass": ("m", "delay_periods"), "damped_mass": ("m", "c", "delay_periods"),
                "mass_mode": ("m", "r", "mode_hz", "zeta", "delay_periods")}
#: Closed-loop samples per design, and of those the samples the plain-Python loop checks.
LOOP_SAMPLES = 3_000
PYTHON_LOOP_SAMPLES = 300
_W100 = 2 * math.pi * 100.0
_M = PAPER_PLANT_DEN[0]          # the paper stage's mass term (codes -> counts): |P(j 2 pi 100)| alike


@dataclass(frozen=True)
class PlantDraw:
    """One fuzz plant: ``kind`` (:data:`PLANT_KINDS`) and its parameters (:data:`PLANT_PARAMS`)."""

    kind: str
    params: tuple[tuple[str, float], ...]

    def p(self, key: str) -> float:
        """The parameter ``key``."""
        return dict(self.params)[key]

    def build(self, fs_hz: float) -> PlantSpec:
        """The plant (DAC codes -> encoder counts) with its input delay at the loop rate ``fs_hz``."""
        if self.kind not in PLANT_PARAMS:
            raise SpecError("fuzz.plant.kind", f"unknown kind {self.kind!r}", ", ".join(PLANT_KINDS))
        delay = self.p("delay_periods") / fs_hz
        if self.kind == "paper":
            return PlantSpec(input_delay_s=delay)
        if self.kind == "integrator":
            num, den = (self.p("k"),), (1.0, 0.0)
        elif self.kind == "free_mass":
            num, den = (1.0,), (self.p("m"), 0.0, 0.0)
        elif self.kind == "damped_mass":
            num, den = (1.0,), (self.p("m"), self.p("c"), 0.0)
        else:
            m, r, w, z = self.p("m"), self.p("r"), 2 * math.pi * self.p("mode_hz"), self.p("zeta")
            # 1/(m s^2) + r/(s^2 + 2 z w s + w^2) over the common denominator m s^2 (s^2 + 2 z w s + w^2)
            num = (1.0 + r * m, 2 * z * w, w * w)
            den = (m, 2 * z * w * m, w * w * m, 0.0, 0.0)
        return PlantSpec(num=num, den=den, input_delay_s=delay, name=f"fuzz {self.kind}")

    def to_dict(self) -> dict:
        """JSON-able form; numbers as ``float.hex`` text (exact round trip)."""
        return {"kind": self.kind, "params": [[k, float(v).hex()] for k, v in self.params]}

    @staticmethod
    def from_dict(d: dict) -> "PlantDraw":
        """The inverse of :meth:`to_dict` for trusted data (files go through
        :func:`resetfx.verification.fuzz_load.design_from_dict`)."""
        return PlantDraw(d["kind"], tuple((k, float.fromhex(v)) for k, v in d["params"]))

    def describe(self) -> str:
        return f"{self.kind}(" + ", ".join(f"{k}={v:.4g}" for k, v in self.params) + ")"


def random_plant(src) -> PlantDraw:
    """A random plant drawn with a fuzz :class:`resetfx.verification.fuzz_design.Source`."""
    kind = src.choice(PLANT_KINDS)
    delay = src.real(0.0, 2.5) if src.boolean(0.6) else 0.0
    if kind == "paper":
        ps = ()
    elif kind == "integrator":
        ps = (("k", 0.0235 * _W100 * src.log_real(0.3, 3.0)),)
    elif kind == "free_mass":
        ps = (("m", _M * src.log_real(0.3, 3.0)),)
    elif kind == "damped_mass":
        m = _M * src.log_real(0.3, 3.0)
        ps = (("m", m), ("c", m * _W100 * src.log_real(0.01, 1.0)))
    else:
        m = _M * src.log_real(0.3, 3.0)
        mode = src.log_real(300.0, 3_000.0)
        # the mode's static gain r / w^2 is 5 .. 50 % of the rigid body's 1 / (m w^2) at w
        ps = (("m", m), ("r", src.log_real(0.05, 0.5) / m), ("mode_hz", mode), ("zeta", src.log_real(0.005, 0.1)))
    return PlantDraw(kind, ps + (("delay_periods", delay),))


@dataclass(frozen=True)
class ClosedLoopCheck:
    """The closed loop of one design: its error trace (counts), and the kernel vs plain-Python verdict."""

    errors: np.ndarray
    ok: bool
    text: str
    n_compared: int


def closed_loop_check(ir: ControllerIR, draw: PlantDraw, n: int = LOOP_SAMPLES,
                      n_python: int = PYTHON_LOOP_SAMPLES, seed: int = 0) -> ClosedLoopCheck:
    """Run ``ir`` in the closed loop with ``draw``'s plant; compare the compiled loop with the
    plain-Python one on the first ``n_python`` samples.

    Parameters
    ----------
    ir : ControllerIR
        The controller (its DAC width is the loop's).
    draw : PlantDraw
        The plant.
    n, n_python : int
        Loop samples, and of those the samples compared with the plain-Python loop.
    seed : int
        Noise seed.

    Returns
    -------
    ClosedLoopCheck
    """
    dac_bits = ir.reg(ir.output).fmt.word_bits
    cfg = LoopConfig(plant=draw.build(ir.fs_hz), rate_hz=ir.fs_hz, clock_hz=ir.fs_hz * 2000, dac_bits=dac_bits)
    sc = Scenario(amplitude_m=10e-6, freq_hz=20.0, noise_level=0.01, seed=seed, duration_s=n / ir.fs_hz, t_ss_s=0.0)
    sig = signals.make_signals(sc, cfg)
    tr = batch.simulate(ir, cfg, sc, record=True, fast=False).trace
    cnt, dac = reference_closed_loop(ir, cfg, sig, n_python)
    k = len(cnt)
    bad = np.flatnonzero((tr.counts[:k] != cnt) | (tr.dac[:k] != dac))
    if bad.size:
        i = int(bad[0])
        text = (f"closed loop with plant {draw.describe()}: sample {i}: kernel count {int(tr.counts[i])} DAC "
                f"{int(tr.dac[i])}, plain-Python loop count {int(cnt[i])} DAC {int(dac[i])}")
        return ClosedLoopCheck(np.asarray(tr.error_counts, dtype=np.int64), False, text, k)
    return ClosedLoopCheck(np.asarray(tr.error_counts, dtype=np.int64), True, "", k)
