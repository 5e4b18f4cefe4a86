"""The paper's results reproduced on the fixed-point loop emulator: one call runs them all.

Owns the reproduction as a study: :func:`reproduce` runs Tables IV, V
and VI (:mod:`resetfx.experiments.paper_tables`), the sweeps and step responses behind
the simulation claims (:mod:`resetfx.experiments.closed_loop`), and checks the paper's qualitative
claims on them (:mod:`resetfx.experiments.claims`); :func:`units_study` tries the readings of the
plant's unstated units (docs/units.md) and ranks them by how well they reproduce Tables IV and V.
Both return frozen results and write nothing: the report, ``tables.json`` and the experiment files are written by :mod:`resetfx.reports.paper_report`.

The paper's numbers and the settings are re-exported here, so ``reproduce.PAPER_TABLE2_DAC`` and
``reproduce.ReproSettings`` name the same objects as in :mod:`resetfx.experiments.paper_tables`.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace

from resetfx.analysis.margins import crossover_hz, phase_margin_deg
from resetfx.core.errors import SpecError

from resetfx.emulation import batch, batch_backend
from resetfx.emulation.kernel_args import controller_tables
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.model.hardware import DAC_LSB_20V, DAC_LSB_NI9263
from resetfx.experiments import closed_loop
from resetfx.experiments.claims import Claim, step_claims, sweep_claims, table_claims
from resetfx.experiments.closed_loop import ShapingResult, StepResult, SweepResult
from resetfx.experiments.paper import PAPER_SEQUENCES, PaperSetup, _kp_native_100hz, setup_from_spec
from resetfx.flow.spec import default_spec
from resetfx.experiments.paper_tables import (PAPER_EXPERIMENT_NOISE_M, PAPER_KP, PAPER_NOISE_LEVEL_PCT,
                                              PAPER_REFERENCE_AMPLITUDE_01UM, PAPER_TABLE1_ERROR_01UM,
                                              PAPER_TABLE2_DAC, PAPER_TABLE3_ERROR_01UM, TABLE3_SEQUENCES,
                                              TABLE_FREQS_HZ, ReproSettings, Tables, match_metrics, run_tables)
from resetfx.model.paper import PiCgLpDesign, paper_plant_ss
from resetfx.model.plant import PlantSpec

__all__ = ["Reproduction", "UnitsStudy", "reproduce", "generic_kernel", "ideal_kernels", "batched_kernels", "units_study", "kp_candidates", "UNIT_READINGS",
           "Claim", "ReproSettings", "Tables", "match_metrics", "run_tables", "PAPER_EXPERIMENT_NOISE_M",
           "PAPER_KP", "PAPER_NOISE_LEVEL_PCT", "PAPER_REFERENCE_AMPLITUDE_01UM", "PAPER_TABLE1_ERROR_01UM",
           "PAPER_TABLE2_DAC", "PAPER_TABLE3_ERROR_01UM", "TABLE3_SEQUENCES", "TABLE_FREQS_HZ"]


@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`reproduce` ran: the tables, the claims, the match metrics and timings, and
    the sweeps (``(sweep, shaping)`` on the hardware and on the ideal loop) and step responses
    behind the simulation claims (None when not run)."""

    setup: dict                    # PaperSetup.describe()
    settings: ReproSettings
    tables: Tables
    claims: tuple[Claim, ...]
    metrics: dict
    timings: dict
    sweep_hardware: tuple[SweepResult, ShapingResult] | None = None
    sweep_ideal: tuple[SweepResult, ShapingResult] | None = None
    steps: StepResult | None = None


def reproduce(setup: PaperSetup | None = None, settings: ReproSettings | None = None, fast: bool = False,
              quiet: bool = False, sweeps: bool = True, steps: bool = True, ideal_sweep: bool = True,
              on_result=None, before_ideal=None, compile_ahead=None, before_steps=None) -> Reproduction:
    """Run Tables IV, V and VI and the sweeps and step responses behind
    the simulation claims on the fixed-point emulator, and check the paper's claims on them.

    Parameters
    ----------
    setup : PaperSetup, optional
        Loop, gain and word lengths (default: the embedded default spec's
        :func:`~resetfx.experiments.paper.setup_from_spec`, the firmware ``generate --paper-set`` writes).
    settings : ReproSettings, optional
        Seeds, timing, signal models (default :class:`ReproSettings`, or its ``fast()`` variant).
    fast : bool
        Fewer seeds, shorter runs, 9 sweep frequencies (when ``settings`` is not given).
    quiet : bool
        No progress output.
    sweeps, ideal_sweep, steps : bool
        Also the pseudo-sensitivity sweeps (on the hardware loop, and on the idealised loop of the
        paper's simulation section) and the step responses.
    on_result : callable, optional
        Called as ``on_result(part, result)`` as soon as each part is done: ``"sensitivity_hardware"``
        and ``"sensitivity_ideal"`` with the pseudo-sensitivity sweep, then ``"sweep_hardware"`` and
        ``"sweep_ideal"`` with their ``(sweep, shaping)`` pair, ``"steps"`` with the step responses
        (the objects the returned :class:`Reproduction` holds), so that a caller can start on
        them (e.g. draw their figures) while the rest runs.
    before_ideal : callable, optional
        Called (and waited for) before the sweeps of the idealised loop: e.g. the wait for
        :func:`ideal_kernels` running in another process.
    compile_ahead : callable, optional
        ``compile_ahead(irs, cfg[, record])`` starts :func:`batched_kernels` of ``irs`` in another
        process and returns a function that waits for it (or None); called once the designs are
        made, for the shaping filter's IRs and (C back-end) the step responses' IRs with traces.
        Without it they are compiled (or loaded) where they run.

    Returns
    -------
    Reproduction
    """
    t_start = time.perf_counter()
    # default: what `resetfx reproduce` runs, the firmware generate writes for the paper's design
    setup = setup or setup_from_spec(default_spec())
    settings = settings or (ReproSettings.fast() if fast else ReproSettings())
    timings = {}
    t0 = time.perf_counter()
    # the firmware of every sequence (a word-length search each, with the spec's firmware), up front
    setup.prepare([(s, False) for s in PAPER_SEQUENCES] + [(s, True) for s in TABLE3_SEQUENCES], quiet)
    timings["designs_s"] = time.perf_counter() - t0
    # the shaping filter's IRs (the hardware shaped sweep, Table VI) run too few samples each (0.4-0.6 M)
    # for run_batch to compile their numba batched kernels by itself, so every run paid 3-4 s of the
    # generic kernel for them: compiled once (later runs load them from the kernel cache); the same bits
    # either way.  The C back-end compiles them by itself (half a second each, under its threshold).
    on_numba = batch_backend.backend() == "numba"
    shaped = [setup.ir(s, True) for s in sorted(set(closed_loop.SHAPING_SEQUENCES) | set(TABLE3_SEQUENCES))]
    wait_shaped = compile_ahead(shaped, setup.cfg) if compile_ahead is not None else None
    # with C, the other process also builds the step responses' kernels (traces kept, one lane per
    # IR): a first run built them one after another inside the step responses (about 2 s)
    wait_steps = (compile_ahead([setup.ir(s) for s in PAPER_SEQUENCES], setup.cfg, True)
                  if compile_ahead is not None and not on_numba and steps else None)

    def shaped_ready():
        if wait_shaped is not None:
            wait_shaped()
        if on_numba:
            batch.prepare_fast_kernels(shaped, setup.cfg, scalar=False)  # loads what the other process compiled
    # the tables run last: they draw no figure, so the figure worker draws the sweeps' and the step
    # responses' figures while they run (run first, they left the worker idle, then the figures
    # were the run's last seconds); every part is a pure function of its inputs, so the order
    # changes nothing in the results
    claims = []
    freqs = closed_loop.default_freqs_hz(settings.sweep_freqs)
    sweep_kw = dict(amplitude_m=settings.sweep_amplitude_m, disturbance_level=settings.disturbance_level,
                    noise_model=settings.noise_model, seeds=settings.sweep_seeds, quiet=quiet)
    hardware = ideal = st = None
    if sweeps:
        t0 = time.perf_counter()
        sw = closed_loop.sensitivity_sweep(setup, freqs, **sweep_kw)
        if on_result is not None:
            on_result("sensitivity_hardware", sw)
        shaped_ready()
        sh = closed_loop.shaping_sweep(setup, freqs, **sweep_kw)
        claims += sweep_claims(sw, "hardware", sh)
        hardware = (sw, sh)
        timings["sweep_hardware_s"] = time.perf_counter() - t0
        if on_result is not None:
            on_result("sweep_hardware", hardware)
        if ideal_sweep:
            t0 = time.perf_counter()
            if before_ideal is not None:
                before_ideal()
            idl = PaperSetup.ideal(setup.kp_native)
            # the idealised loop's shaped sweep is too short per IR (about 0.6 M samples) for run_batch
            # to compile its numba batched kernel by itself, so every run paid 1-2 s of generic kernel
            # for it: compiled once here (later runs load it from the kernel cache); the same bits
            # either way (the C back-end compiles it by itself)
            if on_numba:
                batch.prepare_fast_kernels([idl.ir(s, True) for s in closed_loop.SHAPING_SEQUENCES], idl.cfg,
                                           scalar=False)
            swi = closed_loop.sensitivity_sweep(idl, freqs, **sweep_kw)
            if on_result is not None:
                on_result("sensitivity_ideal", swi)
            shi = closed_loop.shaping_sweep(idl, freqs, **sweep_kw)
            claims += sweep_claims(swi, "ideal", shi)
            ideal = (swi, shi)
            timings["sweep_ideal_s"] = time.perf_counter() - t0
            if on_result is not None:
                on_result("sweep_ideal", ideal)
    if steps:
        t0 = time.perf_counter()
        for wait in (before_steps, wait_steps):
            if wait is not None:
                wait()
        st = closed_loop.step_responses(setup, quiet=quiet)
        claims += step_claims(st)
        timings["steps_s"] = time.perf_counter() - t0
        if on_result is not None:
            on_result("steps", st)
    t0 = time.perf_counter()
    if not sweeps:
        shaped_ready()
    tables = run_tables(setup, settings, quiet)
    timings["tables_s"] = time.perf_counter() - t0
    claims = table_claims(tables) + claims
    timings["total_s"] = time.perf_counter() - t_start
    metrics = {"table1": match_metrics(tables.error_01um, PAPER_TABLE1_ERROR_01UM),
               "table2": match_metrics(tables.dac, PAPER_TABLE2_DAC)}
    if tables.table3:
        metrics["table3"] = match_metrics(tables.table3, PAPER_TABLE3_ERROR_01UM)
    return Reproduction(setup.describe(), settings, tables, tuple(claims), metrics, timings, hardware, ideal, st)


def batched_kernels(irs, cfg: LoopConfig, record: bool = False) -> None:
    """Compile the batched kernels of ``irs`` in the loop ``cfg`` that are not compiled yet (into the
    on-disk kernel cache, where :func:`reproduce` loads them): another process can do this while
    the designs and the first sweeps run; the results do not depend on it.

    Parameters
    ----------
    irs : sequence of ControllerIR
        The IRs.
    cfg : LoopConfig
        Their loop.
    record : bool
        The kernels that keep traces (``block_record``; built only by the C back-end, in half a
        second each: numba's took 14 s).
    """
    entry = "block_record" if record else "block"
    missing = [(ir, int(controller_tables([ir], cfg).phi1_all[0].shape[0])) for ir in irs]
    missing = [(ir, order) for ir, order in missing if not batch_backend.block_available(ir, order, entry)]
    if record:
        for ir, order in missing:
            if batch_backend.backend() == "c":
                batch_backend.block_kernel(ir, order, entry)          # builds the C object into the cache
    elif missing:
        batch.prepare_fast_kernels([ir for ir, _ in missing], cfg, scalar=False)


def generic_kernel(cfg: LoopConfig) -> None:
    """Compile (or load from numba's on-disk cache) the generic closed-loop kernel with traces, the
    one :func:`reproduce`'s step responses run in (an IR with no specialised kernel yet, traces
    kept): the first run on a machine compiled it (about 10 s of CPU) inside the step responses,
    with every other part waiting; another process can do it while the designs and the sweeps run.
    The kernel does not depend on the IR (it interprets the IR's tables), so a design without a
    word-length search serves (:class:`PaperSetup` without firmware: no search, a few ms); the
    results do not depend on it.

    With the C back-end of the batched kernel (:mod:`resetfx.emulation.batch_backend`) the step
    responses run in it (one lane per IR, half a second of compile each, built ahead by
    :func:`batched_kernels`): nothing to do.  (Compiling the word-length searches' IR interpreter
    here too was tried: the designs reached it first, two processes compiled it at once.)

    Parameters
    ----------
    cfg : LoopConfig
        The loop the step responses run in.
    """
    if batch_backend.backend() == "c":
        return
    setup = PaperSetup(cfg, policy=replace(PaperSetup().policy, dac_bits=cfg.dac_bits))
    step = Scenario(reference="step", amplitude_m=1e-6, duration_s=4.0 / cfg.rate_hz, t_ss_s=0.0)
    batch.simulate(setup.ir(PAPER_SEQUENCES[0]), cfg, step, record=True, fast=False)


def ideal_kernels(kp_native: float | None = None) -> None:
    """Compile (or load from the on-disk kernel cache) the batched kernels of the idealised loop's
    IRs, the ones :func:`reproduce`'s idealised sweeps run: another process can do this while the
    hardware sweeps run (a first run compiles them on both cores at once); the results do not depend on it.

    Parameters
    ----------
    kp_native : float, optional
        The setup's ``kp_native`` (:meth:`PaperSetup.ideal`).
    """
    idl = PaperSetup.ideal(kp_native)
    # only those not compiled yet: loading a cached one here would be work the sweep does again
    batched_kernels([idl.ir(s) for s in PAPER_SEQUENCES] + [idl.ir(s, True) for s in closed_loop.SHAPING_SEQUENCES],
                    idl.cfg)


# ---------------------------------------------------------------------------------------------
# Units study
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class UnitsStudy:
    """One row per plant-units reading x Kp reading (x DAC LSB), best first."""

    rows: tuple[dict, ...]


UNIT_READINGS = tuple((i, o) for i in ("dac_code", "V") for o in ("counts", "um", "mm", "m"))


def kp_candidates() -> dict[str, float]:
    """Kp readings in the plant's own units: tuned for 100 Hz, 3980 with FORE written 1/(s + wr),
    and 3980 literally."""
    wr = 2 * math.pi * PiCgLpDesign().wr_hz
    return {"Kp for 100 Hz DF crossover (43.48)": _kp_native_100hz(),
            "Kp = 3980 / wr (FORE read as 1/(s + wr), 41.05)": PAPER_KP / wr,
            "Kp = 3980 literally": PAPER_KP}


def units_study(settings: ReproSettings | None = None, quiet: bool = False, readings=UNIT_READINGS,
                kp_readings: dict[str, float] | None = None) -> UnitsStudy:
    """Every plant-units reading x Kp reading (x DAC LSB for volt inputs) against TABLES 1 and 2.

    Parameters
    ----------
    settings : ReproSettings, optional
        Seeds, timing, signal models (default: :class:`ReproSettings` with three seeds).
    quiet : bool
        No progress output.
    readings : sequence of (str, str)
        (input unit, output unit) readings of the plant (default :data:`UNIT_READINGS`).
    kp_readings : dict, optional
        Name -> Kp in the plant's own units (default :func:`kp_candidates`).

    Returns
    -------
    UnitsStudy
        Rows sorted best first by (DAC factor) x (error factor).
    """
    settings = settings or replace(ReproSettings(), seeds=(0, 1, 2))
    kps = kp_readings if kp_readings is not None else kp_candidates()
    rows = []
    for (iu, ou) in readings:
        lsbs = (DAC_LSB_20V, DAC_LSB_NI9263) if iu == "V" else (DAC_LSB_20V,)
        for kname, kv in kps.items():
            try:
                fc = crossover_hz(PiCgLpDesign(kp=kv).controller(1), paper_plant_ss())
                pm = phase_margin_deg(PiCgLpDesign(kp=kv).controller(1), paper_plant_ss(), fc)
            except SpecError:
                fc, pm = float("nan"), float("nan")
            for lsb in lsbs:
                cfg = LoopConfig(plant=PlantSpec(input_unit=iu, output_unit=ou), dac_lsb_v=lsb)
                setup = PaperSetup(cfg, kp_native=kv)
                t = run_tables(setup, settings, quiet=True, table3=False)
                m1 = match_metrics(t.error_01um, PAPER_TABLE1_ERROR_01UM)
                m2 = match_metrics(t.dac, PAPER_TABLE2_DAC)
                sat = sum(1 for f in TABLE_FREQS_HZ for v in t.dac[f] if v >= cfg.dac_max)
                rows.append({"input_unit": iu, "output_unit": ou, "kp": kname, "kp_native": kv,
                             "dac_lsb": f"{lsb * 2 ** 16:.1f} V/2^16" if iu == "V" else "-",
                             "kp_counts_codes": setup.kp_counts_codes, "df_crossover_hz": fc, "df_pm_deg": pm,
                             "err_geo_mean_ratio": m1["geo_mean_ratio"], "err_factor": m1["mean_abs_log_factor"],
                             "dac_geo_mean_ratio": m2["geo_mean_ratio"], "dac_factor": m2["mean_abs_log_factor"],
                             "dac_cells_within_2x": m2["cells_within_2x"], "dac_cells_saturated": sat,
                             "dac_1hz_no1": t.dac[1][0]})
                if not quiet:
                    sys.stderr.write(f"\r[units] {len(rows)} readings")
                    sys.stderr.flush()
    if not quiet:
        sys.stderr.write("\n")
    rows.sort(key=lambda r: (r["dac_factor"] * r["err_factor"]))
    return UnitsStudy(tuple(rows))
