"""The unknowns a calibration fits, and the model of a measured experiment at given values of them.

Owns :class:`ModelPoint` (values of the unknowns of :mod:`resetfx.experiments.unknowns` -> the
emulated plant and the scenario of each measured experiment), the calibration file's reader
(:func:`load_calibration`), the paper's pinned calibration, and :class:`Evaluator`, which runs every measured experiment on the fixed-point loop
emulator at a point, with the same noise seeds at every point (common random numbers: the
objective of the fit is then a deterministic, nearly continuous function of the unknowns).

The controller is never redesigned: the IRs are the firmware ``generate`` writes for the spec, each
sequence's own design (:class:`resetfx.experiments.firmware.Firmware`, shared by the setup's copies
with a varied plant); only the emulated stage and the signals change.  Plant variations reuse
:func:`resetfx.experiments.study_fields.vary_plant` (the study engine's ``plant.gain_scale``,
``plant.actuator_tau_s``, ``plant.stiffness_scale``, ``plant.input_delay_s``).  Nothing here writes a file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.emulation.batch import Job
from resetfx.emulation.config import LoopConfig
from resetfx.experiments.measured import Experiment, Measured
from resetfx.experiments.paper import SUMMARY_COLUMN, PaperSetup, run_jobs
from resetfx.experiments.paper_tables import ReproSettings
from resetfx.experiments.study_fields import vary_plant
from resetfx.experiments.unknowns import MAX_FITTED, UNKNOWNS, Unknown, check_unknown

__all__ = ["MAX_FITTED", "UNKNOWNS", "Unknown", "check_unknown", "ModelPoint", "Evaluation", "Evaluator",
           "PAPER_CALIBRATION", "PAPER_HOLDOUT", "PAPER_NOISE_MODEL", "parse_calibration", "load_calibration"]


@dataclass(frozen=True)
class ModelPoint:
    """Values of the unknowns (missing ones at their nominal value) and what they make of the loop."""

    values: tuple[tuple[str, float], ...]

    @staticmethod
    def of(values: dict) -> "ModelPoint":
        for k, v in values.items():
            u = check_unknown(k, f"calibrate.{k}")
            lo, hi = u.limits
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise SpecError(f"calibrate.{k}", f"{v!r:.40} is out of range", f"{lo:g} .. {hi:g}")
        return ModelPoint(tuple(sorted((k, float(v)) for k, v in values.items())))

    def get(self, name: str) -> float:
        return dict(self.values).get(name, UNKNOWNS[name].nominal)

    def loop(self, cfg: LoopConfig) -> LoopConfig:
        """The loop with the emulated plant varied (the controller's design plant is not touched)."""
        var = []
        if self.get("plant_gain") != 1.0:
            var.append(("plant.gain_scale", self.get("plant_gain")))
        if self.get("actuator_tau_ms") > 0.0:
            var.append(("plant.actuator_tau_s", self.get("actuator_tau_ms") * 1e-3))
        if self.get("stiffness_scale") != 1.0:
            var.append(("plant.stiffness_scale", self.get("stiffness_scale")))
        delay = self.get("loop_delay_samples") / cfg.rate_hz
        if delay > 0.0:
            var.append(("plant.input_delay_s", cfg.plant.input_delay_s + delay))
        return replace(cfg, plant=vary_plant(cfg.plant, var)) if var else cfg

    def settings(self, base: ReproSettings) -> ReproSettings:
        """The table runs' settings at this point: disturbance level and noise amplitudes scaled."""
        return replace(base, disturbance_level=base.disturbance_level * self.get("disturbance_scale"),
                       noise_scale=base.noise_scale * self.get("noise_scale"))

    def setup(self, setup: PaperSetup) -> PaperSetup:
        """``setup`` with the emulated plant varied; the controller gain pinned to the one that ran."""
        return replace(setup, cfg=self.loop(setup.cfg), kp_native=setup.kp_native_value)


@dataclass(frozen=True)
class Evaluation:
    """The model's statistics of every measured experiment at one point, per seed.

    ``per_seed[i, s, k]``: experiment ``i`` (the order of :attr:`Measured.experiments`), seed ``s``,
    statistic ``k`` of :data:`resetfx.experiments.measured.STATISTICS` (in the file's units).
    """

    point: ModelPoint
    per_seed: np.ndarray

    def cells(self, seed_weights: np.ndarray | None = None) -> np.ndarray:
        """Mean over seeds (weighted, for a bootstrap resample): ``[experiment, statistic]``."""
        if seed_weights is None:
            return self.per_seed.mean(axis=1)
        w = np.asarray(seed_weights, dtype=float)
        return np.tensordot(self.per_seed, w / w.sum(), axes=([1], [0]))


class Evaluator:
    """Runs the measured experiments at a :class:`ModelPoint` (memoised by point).

    Parameters
    ----------
    setup : PaperSetup
        The loop hardware, controller gain, word lengths and design (the spec's).
    measured : Measured
        The experiments and their measured statistics.
    seeds : sequence of int
        The noise seeds, the same at every point (common random numbers).
    settings : ReproSettings
        Timing and signal models (steady-state rule, disturbance, noise model).
    """

    def __init__(self, setup: PaperSetup, measured: Measured, seeds, settings: ReproSettings):
        self.setup = setup
        self.measured = measured
        self.seeds = tuple(int(s) for s in seeds)
        self.settings = replace(settings, noise_model=measured.noise_model)
        self.cache: dict[ModelPoint, Evaluation] = {}
        self.runs = 0
        self.samples = 0
        self.wall_s = 0.0
        self._irs = {(e.sequence, e.shaping): setup.ir(e.sequence, e.shaping) for e in measured.experiments}
        self._prepared: set[int] = set()

    def jobs(self, point: ModelPoint) -> list[Job]:
        st = point.settings(self.settings)
        out = []
        for e in self.measured.experiments:
            ir = self._irs[(e.sequence, e.shaping)]
            for sd in self.seeds:
                out.append(Job(ir, st.scenario(e.amplitude_m, e.freq_hz, e.noise_m * st.noise_scale, sd)))
        return out

    def __call__(self, point: ModelPoint) -> Evaluation:
        hit = self.cache.get(point)
        if hit is not None:
            return hit
        cfg = point.loop(self.setup.cfg)
        order = cfg.plant.ss().order
        if order not in self._prepared:
            # the batched kernels are specialised per plant order (an actuator lag adds a state): without
            # this, an evaluation's few jobs per IR would not pay for a compile and run in the generic
            # kernel, 3-4x the CPU of the batched one
            from resetfx.emulation import batch
            batch.prepare_fast_kernels(sorted(set(self._irs.values()), key=lambda ir: ir.digest()), cfg, scalar=False)
            self._prepared.add(order)
        jobs = self.jobs(point)
        br = run_jobs(jobs, cfg, "calibrate", quiet=True)
        res = self.setup.cfg.encoder_resolution_m
        cols = br.summary[:, [SUMMARY_COLUMN["max_abs_e_counts"], SUMMARY_COLUMN["max_abs_dac"],
                              SUMMARY_COLUMN["rms_e_counts"]]]
        cols = cols * np.array([res * 1e6, 1.0, res * 1e6])         # counts -> um, codes, counts -> um
        ev = Evaluation(point, cols.reshape(len(self.measured.experiments), len(self.seeds), 3))
        self.cache[point] = ev
        self.runs += len(jobs)
        self.samples += br.samples
        self.wall_s += br.wall_s
        return ev


def experiment_key(e: Experiment) -> tuple:
    """What makes two measured rows the same experiment (the simulation is shared)."""
    return (e.freq_hz, e.amplitude_m, e.sequence, e.shaping, e.noise_m)


#: The paper's calibration, exactly as ``resetfx calibrate builtin:paper examples/paper_measured.toml`` fits it
#: (docs/reproduce.md), on the firmware ``generate`` writes (each sequence's searched word lengths):
#: what ``resetfx reproduce --calibrated`` uses without a file, and what
#: tests/experiments/test_calibrate.py pins (cells near x1.5 move with the last digits).
PAPER_CALIBRATION = ModelPoint((("actuator_tau_ms", 0.579689044), ("noise_scale", 0.7306949456158043),
                                ("plant_gain", 0.8553769201366865)))
#: The hold-out fit of the same run (without 5 and 15 Hz); its predictions of those cells are pinned too.
PAPER_HOLDOUT = ModelPoint((("actuator_tau_ms", 0.576200169), ("noise_scale", 0.7542002650787129),
                            ("plant_gain", 0.8874540350625945)))
PAPER_NOISE_MODEL = "uniform"


def parse_calibration(data: dict, where: str = "calibration") -> tuple[ModelPoint, str]:
    """The ``[calibration]`` table of a ``calibration.toml`` (written by ``resetfx calibrate``), checked.

    Parameters
    ----------
    data : dict
        The parsed file.
    where : str
        The table's name in errors.

    Returns
    -------
    tuple
        ``(point, noise_model)``.
    """
    from resetfx.core.errors import SpecTypeError
    from resetfx.core.spec_values import plain
    from resetfx.emulation.config import NOISE_MODELS
    t = plain(data.get(where)) if isinstance(data, dict) else None
    if not isinstance(t, dict):
        raise SpecError(where, "is required", "a [calibration] table of unknown = value")
    values = {}
    noise_model = "uniform"
    for k, v in t.items():
        if k == "noise_model":
            if v not in NOISE_MODELS:
                raise SpecError(f"{where}.noise_model", f"unknown noise model {str(v)[:40]!r}", ", ".join(NOISE_MODELS))
            noise_model = v
            continue
        u = check_unknown(k, f"{where}.{k}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecTypeError(f"{where}.{k}", "a number", v)
        lo, hi = u.limits
        if not (math.isfinite(float(v)) and lo <= float(v) <= hi):
            raise SpecError(f"{where}.{k}", f"{v!r:.40} is out of range", f"{lo:g} .. {hi:g} {u.unit}")
        values[k] = float(v)
    return ModelPoint.of(values), noise_model


def load_calibration(path) -> tuple[ModelPoint, str]:
    """:func:`parse_calibration` of the TOML file at ``path`` (errors name ``calibration``)."""
    from resetfx.core.spec_values import read_toml
    try:
        data, _ = read_toml(path)
    except SpecError as exc:
        raise SpecError("--calibrated", exc.message, exc.allowed) from None
    return parse_calibration(data)
