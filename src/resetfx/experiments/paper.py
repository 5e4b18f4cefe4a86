"""The paper's closed-loop setup: loop hardware, controller gain and word lengths, and batch runs.

Owns :class:`PaperSetup` (the loop configuration, the proportional gain in counts -> codes and the
word-length policy of a run of the paper's PI+CgLp; it builds and caches the IRs and float
controllers of the four sequences, or takes them from a :class:`~resetfx.experiments.firmware.Firmware`),
:func:`setup_from_spec` (the same for a spec's own stage, with the firmware ``generate`` writes for
each sequence) and :func:`run_jobs` (:func:`resetfx.emulation.batch.run_batch` in chunks, with progress and
within the memory budget; on the current runner of :mod:`resetfx.experiments.tasks`, e.g. a
Dask cluster).  The studies that use them are in :mod:`resetfx.experiments.closed_loop`
and :mod:`resetfx.experiments.reproduce`; nothing here writes a file.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from resetfx.analysis.tuning import kp_for_crossover
from resetfx.core import budget
from resetfx.model import discretise
from resetfx.model.paper import PiCgLpDesign, paper_plant_ss
from resetfx.emulation import batch, batch_backend, float_controller, loop_blocks, signals
from resetfx.experiments import chunking, tasks
from resetfx.experiments.firmware import Firmware
from resetfx.flow import loop_setup
from resetfx.fixedpoint import quantise
from resetfx.core.errors import SpecError
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.core.progress import Progress
from resetfx.emulation.batch import Job
from resetfx.emulation.config import LoopConfig, Scenario

PAPER_SEQUENCES = (1, 2, 3, 4)
PAPER_NOISE_LEVELS = (0.001, 0.01, 0.03)
#: Column of each summary statistic in a batch's summary array.
SUMMARY_COLUMN = {name: i for i, name in enumerate(loop_blocks.SUMMARY_FIELDS)}


@functools.lru_cache(maxsize=None)
def _kp_native_100hz() -> float:
    """Kp that gives the paper's 100 Hz DF crossover with P(s) numerically as written (43.48)."""
    return kp_for_crossover(PiCgLpDesign(), paper_plant_ss())


@dataclass(frozen=True)
class PaperSetup:
    """Loop hardware, controller gain and word lengths of a run of the paper's PI+CgLp.

    ``kp_native`` is the proportional gain in the plant's own units (plant-input unit per
    plant-output unit); None means "tuned for the 100 Hz DF crossover" (43.48 with P numerically
    as written, identical in every units reading).  :attr:`kp_counts_codes` converts it to the
    FPGA's DAC codes per encoder count with :meth:`resetfx.model.plant.PlantSpec.gain_to_counts_codes`.

    ``firmware``, when given, decides the controllers: :meth:`ir` and :meth:`discrete` are its designs'
    (the word lengths ``generate`` writes, per sequence), and ``kp_native``, ``policy``, ``method`` and
    ``design`` only describe them; ``cfg`` is then the emulated stage alone (a calibration varies it,
    the controllers stay).
    """

    cfg: LoopConfig = field(default_factory=LoopConfig)
    kp_native: float | None = None
    policy: quantise.WordLengthPolicy = field(default_factory=lambda: quantise.POLICIES["default"])
    method: str = "tustin"
    design: PiCgLpDesign = field(default_factory=PiCgLpDesign)
    firmware: Firmware | None = None
    _cache: dict = field(default=None, init=False, compare=False, hash=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_cache", {})     # per instance; dataclasses.replace() starts afresh
        if not isinstance(self.cfg, LoopConfig):
            raise SpecError("setup.cfg", f"expected a LoopConfig, got {type(self.cfg).__name__}", "a LoopConfig")
        if isinstance(self.policy, str):
            if self.policy not in quantise.POLICIES:
                raise SpecError("setup.policy", f"unknown policy {self.policy!r}", ", ".join(quantise.POLICIES))
            object.__setattr__(self, "policy", quantise.POLICIES[self.policy])
        if self.kp_native is not None:
            v = float(self.kp_native)
            if not math.isfinite(v) or v <= 0:
                raise SpecError("setup.kp_native", f"must be positive, got {self.kp_native!r}", "> 0")
        if self.policy.dac_bits != self.cfg.dac_bits:
            raise SpecError("setup.policy.dac_bits", f"IR DAC width {self.policy.dac_bits} differs from the loop's "
                            f"{self.cfg.dac_bits}", "the same DAC width in policy and LoopConfig")

    @staticmethod
    def ideal(kp_native: float | None = None) -> "PaperSetup":
        """An idealised loop for the paper's *simulation* section: 1 nm encoder, 24-bit DAC (no
        saturation, negligible quantisation), same plant and controller."""
        cfg = LoopConfig(encoder_resolution_m=1e-9, dac_bits=24)
        pol = replace(quantise.POLICIES["default"], input_bits=24, dac_bits=24)
        return PaperSetup(cfg, kp_native, pol)

    @property
    def kp_native_value(self) -> float:
        return float(self.kp_native) if self.kp_native is not None else _kp_native_100hz()

    @property
    def kp_counts_codes(self) -> float:
        c = self.cfg
        return c.plant.gain_to_counts_codes(self.kp_native_value, c.dac_lsb_v, c.encoder_resolution_m)

    def counts_design(self) -> PiCgLpDesign:
        return replace(self.design, kp=self.kp_counts_codes)

    def discrete(self, sequence: int, shaping: bool = False) -> discretise.DiscreteController:
        key = ("dc", sequence, shaping)
        if key not in self._cache and self.firmware is not None:
            self._cache[key] = self.firmware.design(sequence, shaping).dc
        elif key not in self._cache:
            ctrl = self.counts_design().controller(sequence, shaping=shaping)
            self._cache[key] = discretise.discretise(ctrl, self.cfg.rate_hz, self.method)
        return self._cache[key]

    def ir(self, sequence: int, shaping: bool = False) -> ControllerIR:
        key = ("ir", sequence, shaping)
        if key not in self._cache and self.firmware is not None:
            self._cache[key] = self.firmware.ir(sequence, shaping)
        elif key not in self._cache:
            self._cache[key] = quantise.build_ir(self.discrete(sequence, shaping), self.policy)
        return self._cache[key]

    def prepare(self, keys, quiet: bool = True) -> None:
        """Build the IRs of ``keys`` ((sequence, shaping) pairs) now, with progress: with a
        :class:`Firmware` each may be a word-length search (about a second)."""
        keys = [k for k in dict.fromkeys((int(s), bool(h)) for s, h in keys) if ("ir",) + k not in self._cache]
        prog = Progress("designs", len(keys), quiet or self.firmware is None or not keys, unit="designs")
        for s, h in keys:
            self.ir(s, h)
            prog.step(f"sequence {s}{' with shaping' if h else ''}")
        prog.done()

    def ran(self) -> dict[str, dict[str, str]]:
        """The IRs this setup has built so far (the ones its studies ran), by ``"N"`` or
        ``"N shaping"``: their digest and word-length policy."""
        irs = sorted((k[1], k[2], v) for k, v in self._cache.items() if k[0] == "ir")
        return {f"{s}{' shaping' if h else ''}": {"digest": self._digest(s, h, ir),
                                                  "policy": ir.meta_dict().get("policy", "")}
                for s, h, ir in irs}

    def _digest(self, sequence: int, shaping: bool, ir: ControllerIR) -> str:
        # once per IR: every result's describe() names the digests, and each is a canonical
        # JSON text of the IR hashed (tens of ms for the seven IRs of a reproduction)
        key = ("digest", sequence, shaping)
        if key not in self._cache:
            self._cache[key] = ir.digest()
        return self._cache[key]

    def ir_digests(self) -> dict[str, str]:
        """The digests of :meth:`ran`, as ``float_vs_fixed.json`` writes them."""
        return {k: v["digest"] for k, v in self.ran().items()}

    def float_controller(self, sequence: int, shaping: bool = False) -> float_controller.FloatLoopController:
        key = ("fl", sequence, shaping)
        if key not in self._cache:
            ir = self.ir(sequence, shaping)
            self._cache[key] = float_controller.FloatLoopController(self.discrete(sequence, shaping), "half_up",
                                                        self.policy.input_bits, ir.latency_cycles, *ir.reset_law)
        return self._cache[key]

    def describe(self, ran=None) -> dict:
        """The setup as plain data for a result's JSON: the loop, the gain, the word lengths and
        ``ir_digests``/``ir_policies`` of the IRs that ran (``ran``: the (sequence, shaping) pairs of
        a study; None: every IR this setup has built)."""
        c = self.cfg
        built = self.ran()
        if ran is not None:
            want = {f"{int(s)}{' shaping' if h else ''}" for s, h in ran}
            built = {k: v for k, v in built.items() if k in want}
        policy = self.policy.label()
        if self.firmware is not None:
            # the word lengths are each design's own (its search), not one policy for all
            policy = "the design's per sequence (ir_policies)"
        return {"plant_units": c.plant.label(), "kp_native": self.kp_native_value,
                "kp_counts_codes": self.kp_counts_codes, "encoder_resolution_m": c.encoder_resolution_m,
                "encoder_rounding": c.encoder_rounding, "dac_bits": c.dac_bits, "dac_lsb_v": c.dac_lsb_v,
                "clock_hz": c.clock_hz, "rate_hz": c.rate_hz, "policy": policy, "method": self.method,
                "firmware": "as generate writes it (each sequence's design)" if self.firmware is not None
                else "rebuilt with this policy", "ir_digests": {k: v["digest"] for k, v in built.items()},
                "ir_policies": {k: v["policy"] for k, v in built.items()},
                "base_word_lengths": {f"{n}{' shaping' if h else ''}": why for (n, h), why
                                      in (self.firmware.base_word_lengths.items() if self.firmware is not None else ())}}


# ---------------------------------------------------------------------------------------------
# Running many jobs with progress
# ---------------------------------------------------------------------------------------------

def run_jobs(jobs: Sequence[Job], cfg: LoopConfig, label: str = "loop", quiet: bool = False, record: bool = False,
             parallel: bool = True, chunks: int = 1) -> batch.BatchResult:
    """:func:`resetfx.emulation.batch.run_batch` in as few chunks as the memory budget allows (or
    ``chunks``); results identical.  One chunk by default: the batched kernel's lanes refill from
    one queue per IR, and the more jobs of an IR a batch holds, the less its lanes idle while the
    queue drains (the paper's sweep: 99 % busy in one chunk, 73-90 % in two).  Several chunks hold
    whole IRs where they fit (:mod:`resetfx.experiments.chunking`: the paper's tables, two chunks,
    went from 63 % to 90 % of the lanes busy).

    Inside a :func:`resetfx.experiments.tasks.use_runner` block with a cluster runner, the jobs
    (unless ``record``: traces stay local) run as tasks on it, grouped by controller."""
    jobs = list(jobs)
    prog = Progress(label, len(jobs), quiet, unit="runs")
    if not jobs:
        return batch.run_batch(jobs, cfg, record, parallel)
    runner = tasks.current_runner()
    if not record and not isinstance(runner, tasks.LocalRunner):
        return _run_on(runner, jobs, cfg, prog)
    n_chunks = max(1, min(int(chunks), len(jobs) // 4 or 1))
    # more chunks when the jobs are long (a high loop rate): each batch's arrays then stay within
    # half the memory budget, which run_batch checks
    lens = [j.scenario.n_samples(cfg.rate_hz) for j in jobs]
    total = sum(lens)
    need = math.ceil(budget.loop_batch_bytes(total, record) / (budget.MEMORY_BUDGET_BYTES / 2))
    n_chunks = min(len(jobs), max(n_chunks, need))
    if n_chunks > 1:
        # whole IRs per chunk where they fit: an IR's runs share its lanes (experiments/chunking)
        room = int(budget.MEMORY_BUDGET_BYTES / 2) // max(1, budget.loop_batch_bytes(1, record))
        parts = chunking.chunk_jobs([j.controller for j in jobs], lens, n_chunks, room)
        n_chunks = len(parts)
    else:
        parts = [np.arange(len(jobs))]
    if n_chunks > 1 and not record:
        # each chunk alone may be too short to pay for compiling the batched kernel of an IR
        # ("auto"), the whole study is not: compile (or load) it once, here, for IRs with enough work
        # (enough for the back-end's compile: batch_backend.min_samples)
        per_ir: dict = {}
        for j in jobs:
            if isinstance(j.controller, ControllerIR) and not (isinstance(j.scenario, Scenario) and j.scenario.faults):
                per_ir[j.controller] = per_ir.get(j.controller, 0) + j.scenario.n_samples(cfg.rate_hz)
        big = [c for c, n in per_ir.items() if n >= batch_backend.min_samples(batch.FAST_MIN_SAMPLES)]
        # numba's batched kernel for an IR whose study is long enough to repay its compile (the
        # per-study rule; a single batch is judged by batch_backend.block_kernel)
        huge = [c for c in big if per_ir[c] >= batch_backend.NUMBA_COMPILE_MIN_SAMPLES]
        if huge:
            batch.prepare_fast_kernels(huge, cfg, batched="numba", scalar=False)
        if len(huge) < len(big):
            batch.prepare_fast_kernels([c for c in big if c not in huge], cfg, scalar=False)
    summary = np.zeros((len(jobs), loop_blocks.N_SUMMARY))
    traces = [None] * len(jobs) if record else None
    wall, samples, batched, lane_samples, cpu = 0.0, 0, 0, 0, 0.0
    for p in parts:
        chunk = [jobs[i] for i in p]
        br = batch.run_batch(chunk, cfg, record, parallel, signals=_shared_signals(chunk, cfg, record))
        summary[p] = br.summary
        if record:
            for k, i in enumerate(p):
                traces[i] = br.traces[k]
        wall += br.wall_s
        samples += br.samples
        batched += br.batched_samples
        lane_samples += br.lane_samples
        cpu += br.batched_cpu_s
        prog.step("simulations", len(p))
    prog.done()
    return batch.BatchResult(tuple(jobs), summary, traces, wall, samples, batched, lane_samples, cpu)


def _shared_signals(jobs: list[Job], cfg: LoopConfig, record: bool) -> list | None:
    """The signals of ``jobs``, made once per distinct scenario: the sequences of a table or a sweep
    run the same scenarios (reference, noise and disturbance are functions of the scenario and the
    loop alone), and making them cost more than simulating them.  Checked against the memory budget
    first, as :func:`resetfx.emulation.batch.run_batch` does when it makes them.  None (run_batch
    makes them) with ``record`` (each trace holds its own arrays) or when a scenario cannot be a
    dictionary key."""
    if record:
        return None
    total_n = sum(j.scenario.n_samples(cfg.rate_hz) for j in jobs)
    budget.check_memory("loop.rate_hz", budget.loop_batch_bytes(total_n, record),
                        f"a batch of {len(jobs)} closed-loop runs ({total_n} samples)",
                        "fewer or shorter runs per batch, or a lower loop.rate_hz")
    made: dict = {}
    out = []
    try:
        for j in jobs:
            sig = made.get(j.scenario)
            if sig is None:
                sig = made[j.scenario] = signals.make_signals(j.scenario, cfg)
            out.append(sig)
    except TypeError:               # an unhashable scenario field: no sharing
        return None
    return out


def _run_on(runner, jobs: list[Job], cfg: LoopConfig, prog: Progress) -> batch.BatchResult:
    """The jobs as tasks (grouped by controller) on ``runner`` (a cluster); rows back in job order."""
    work, index = tasks.split_jobs(jobs, cfg)
    summary = np.zeros((len(jobs), loop_blocks.N_SUMMARY))
    wall, samples = 0.0, 0
    for k, res in runner.map(work):
        summary[index[k]] = res.summary
        wall += res.wall_s
        samples += res.samples
        prog.step("simulations", len(index[k]))
    prog.done()
    return batch.BatchResult(tuple(jobs), summary, None, wall, samples)


def setup_from_spec(spec, design=None) -> PaperSetup | None:
    """The experiments' setup for a PI+CgLp spec: the spec's loop hardware and plant units, and the
    firmware ``generate`` writes (:class:`~resetfx.experiments.firmware.Firmware`): in each sequence,
    with or without the shaping filter, the IR of the spec's design with its own word-length search,
    made on first use.  Every experiment command and ``resetfx build`` run these (the one helper).

    Parameters
    ----------
    spec : resetfx.flow.spec.Spec
        The design spec.
    design : resetfx.flow.pipeline.Design, optional
        The spec's own design, already built: reused for its own sequence (no second search); its
        policy is the one :meth:`PaperSetup.describe` names.

    Returns
    -------
    PaperSetup or None
        None for a custom controller (the paper's sequences need the PI+CgLp structure).
    """
    if spec.design is None:
        return None
    cfg = loop_setup.loop_config_from_spec(spec)
    policy = design.policy if design is not None else spec.fixed_point.policy
    return PaperSetup(cfg, spec.design.kp, policy, spec.method, spec.design, Firmware(spec, design))
