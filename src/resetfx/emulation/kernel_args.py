"""The arguments of the loop kernels, written once: their layout, how a batch is packed into it and
the per-simulation views both kernels receive.

Owns the named tuples that numba passes to the compiled loop (the kernels unpack them once, before
their loops: an array read out of a tuple inside the loop would cost a reference count per access):

* :class:`BatchArgs`, everything one batch gives the generic kernel's drivers
  (:mod:`resetfx.emulation.kernel`): the concatenated controllers (:class:`ControllerTables`), the
  loop's scalars (:class:`LoopConstants`), the concatenated signals and fault tables of the jobs
  (:class:`JobTables`) and the output arrays (:class:`TraceTables`);
* the views one simulation runs on, cut out of a :class:`BatchArgs` by :func:`_registers`,
  :func:`_plant_view`, :func:`_job_view` and :func:`_trace_view`: plain Python functions that the
  specialised kernels' driver calls as they are and the generic kernel calls compiled (``*_nb``), so
  both kernels see the same slices.  A specialised kernel's ``sim(regs, plant, hw, job, tr)``
  (``templates/python/kernel.py.j2``) and the generic ``_sim_one(ctl, plant, hw, job, tr)`` take them.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numba import njit

from resetfx.core.errors import SpecError
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.emulate import N_COLS, flatten, initial_registers
from resetfx.emulation.float_controller import _flatten_float
from resetfx.emulation.loop_blocks import N_SUMMARY
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.model.plant import PlantSpec, SplitZoh


# ---------------------------------------------------------------------------------------------
# Layout
# ---------------------------------------------------------------------------------------------

class ControllerTables(NamedTuple):
    """Every distinct controller of a batch, concatenated: controller ``c`` owns rows
    ``[x_off[c], x_off[c + 1])`` of each ``*_all`` table (``cf_off`` indexes coef, src and align)."""

    kinds: np.ndarray         # 0: fixed-point IR (generic interpreter), 1: float64 controller
    op_off: np.ndarray
    cf_off: np.ndarray
    ss_off: np.ndarray
    rg_off: np.ndarray
    ops_all: np.ndarray       # (n_ops, emulate.N_COLS) op table of the flat IRs
    coef_all: np.ndarray
    src_all: np.ndarray
    align_all: np.ndarray
    ss_all: np.ndarray        # step starts
    regs0_all: np.ndarray     # initial register files
    raw_idx: np.ndarray       # register of the raw input, per controller
    out_idx: np.ndarray       # register of the DAC output, per controller
    fl_off: np.ndarray
    flag_all: np.ndarray      # reset-flag registers
    fi_off: np.ndarray
    fi_all: np.ndarray        # float controllers' int layout (float_controller._flatten_float)
    fc_off: np.ndarray
    fc_all: np.ndarray        # float controllers' coefficients
    fdac_round: np.ndarray    # 1: round the float output to an integer code
    err_min: np.ndarray       # error saturation of the float controllers (counts)
    err_max: np.ndarray
    phi1_all: np.ndarray      # split-ZOH plant matrices, per controller (its latency sets the split)
    gam1_all: np.ndarray
    phi2_all: np.ndarray
    gam2_all: np.ndarray
    cvec: np.ndarray          # plant output row C
    dfeed: float              # plant feedthrough D
    qdelay_all: np.ndarray    # whole loop periods q of the plant's input delay, per controller (SplitZoh)


class LoopConstants(NamedTuple):
    """The loop hardware as the kernels use it (unit conversions and DAC limits)."""

    in_per_code: float        # plant-input units per DAC code
    out_to_counts: float      # encoder counts per plant-output unit
    out_to_m: float           # metres per plant-output unit
    inv_res: float            # encoder counts per metre
    enc_round: int            # 1: round to the nearest count, 0: floor
    dac_min: float            # most negative DAC code
    dac_max: float            # largest DAC code
    res_m: float              # metres per encoder count


class JobTables(NamedTuple):
    """Every job of a batch: its controller and its signals and fault tables, concatenated (job ``s``
    owns samples ``[sig_off[s], sig_off[s + 1])`` of the traces; its signals are the same number of
    samples from ``sig_at[s]`` of the ``*_all`` arrays, where the jobs that share a Signals object
    share them: the sequences of a sweep run the same scenarios, and copying each once per job
    was a serial copy of 24 bytes per sample before every batch)."""

    cidx: np.ndarray          # controller of each job (row of ControllerTables)
    feedback: np.ndarray      # 1: closed loop, 0: the error input is the reference itself
    sig_off: np.ndarray
    sig_at: np.ndarray        # where each job's signals start in ref_all, noise_all, dist_all
    ref_all: np.ndarray       # reference, encoder counts (int64)
    noise_all: np.ndarray     # measurement noise, metres
    dist_all: np.ndarray      # disturbance, plant-input units
    k_ss: np.ndarray          # first steady-state sample
    gl_off: np.ndarray
    gl_all: np.ndarray        # (n, 2) encoder glitches: sample, count offset (Faults.kernel_tables)
    win_off: np.ndarray
    win_all: np.ndarray       # (n, 3) DAC fault windows: first sample, end sample, mode


class TraceTables(NamedTuple):
    """What the kernels write: summary rows always, full traces when ``record`` (else empty arrays)."""

    record: int
    tr_y: np.ndarray          # position, metres
    tr_cnt: np.ndarray        # latched encoder count
    tr_e: np.ndarray          # error, counts
    tr_dac: np.ndarray        # code the DAC put out
    tr_cmd: np.ndarray        # code the controller commanded
    tr_res: np.ndarray        # resets fired
    summ: np.ndarray          # (n_jobs, N_SUMMARY)


class BatchArgs(NamedTuple):
    """The whole argument list of the generic kernel's drivers."""

    ctrl: ControllerTables
    hw: LoopConstants
    jobs: JobTables
    out: TraceTables


class ControllerView(NamedTuple):
    """One controller of :class:`ControllerTables`, as the generic kernel runs it."""

    kind: int
    regs: np.ndarray          # a fresh copy of the initial register file
    ops: np.ndarray
    coef: np.ndarray
    src: np.ndarray
    align: np.ndarray
    step_start: np.ndarray
    raw_idx: int
    out_idx: int
    flag_idx: np.ndarray
    fi: np.ndarray
    fc: np.ndarray
    fdac_round: int
    err_min: float
    err_max: float


class PlantMatrices(NamedTuple):
    """The exact split-ZOH plant of one controller's loop (:class:`resetfx.model.plant.SplitZoh`)."""

    phi1: np.ndarray
    gam1: np.ndarray
    phi2: np.ndarray
    gam2: np.ndarray
    cvec: np.ndarray
    dfeed: float
    qdelay: int               # whole periods of input delay: u[k-q-1] on [0, r), u[k-q] on [r, T)


class JobView(NamedTuple):
    """The signals and fault tables of one simulation."""

    feedback: int
    ref: np.ndarray
    noise_m: np.ndarray
    dist: np.ndarray
    k_ss: int
    glitches: np.ndarray
    windows: np.ndarray


class TraceView(NamedTuple):
    """The output slices of one simulation (empty trace arrays unless ``record``)."""

    record: int
    tr_y: np.ndarray
    tr_cnt: np.ndarray
    tr_e: np.ndarray
    tr_dac: np.ndarray
    tr_cmd: np.ndarray
    tr_res: np.ndarray
    summ: np.ndarray          # the job's summary row


# ---------------------------------------------------------------------------------------------
# Packing a batch
# ---------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=64)
def _split_zoh(plant: PlantSpec, period_s: float, split_s: float) -> SplitZoh:
    return SplitZoh.from_plant(plant, period_s, split_s)


def controller_tables(ctrls, cfg: LoopConfig) -> ControllerTables:
    """Concatenate every distinct controller into the kernel's flat arrays.

    Parameters
    ----------
    ctrls : sequence of ControllerIR or FloatLoopController
        The batch's distinct controllers, in row order.
    cfg : LoopConfig
        The loop (its plant and period set the split-ZOH matrices, with each controller's latency).

    Returns
    -------
    ControllerTables
    """
    kinds, op_off, cf_off, ss_off, rg_off, fl_off, fi_off, fc_off = [], [0], [0], [0], [0], [0], [0], [0]
    ops_l, coef_l, src_l, align_l, ss_l, regs_l, flag_l, fi_l, fc_l = [], [], [], [], [], [], [], [], []
    raw_idx, out_idx, fdac, emin, emax, phis = [], [], [], [], [], []
    for c in ctrls:
        if isinstance(c, ControllerIR):
            f = flatten(c)
            kinds.append(0)
            ops_l.append(f.ops)
            coef_l.append(f.coef)
            src_l.append(f.src)
            align_l.append(f.align)
            ss_l.append(f.step_start)
            regs_l.append(initial_registers(c))
            flag_l.append(f.flag_idx)
            raw_idx.append(f.raw_input)
            out_idx.append(f.output)
            fi_l.append(np.array([0, 0, 0], dtype=np.int64))
            fc_l.append(np.zeros(0))
            fdac.append(1)
            e = c.reg("e").fmt if "e" in c._index else c.reg(c.raw_input).fmt
            emin.append(float(e.min_int))
            emax.append(float(e.max_int))
            lat = c.latency_cycles
        else:
            fi, fc = _flatten_float(c.dc, c.zero_test, c.zeno_guard)
            kinds.append(1)
            ops_l.append(np.zeros((0, N_COLS), dtype=np.int64))
            coef_l.append(np.zeros(0, dtype=np.int64))
            src_l.append(np.zeros(0, dtype=np.int64))
            align_l.append(np.zeros(0, dtype=np.int64))
            ss_l.append(np.zeros(1, dtype=np.int64))
            regs_l.append(np.zeros(1, dtype=np.int64))
            flag_l.append(np.zeros(0, dtype=np.int64))
            raw_idx.append(0)
            out_idx.append(0)
            fi_l.append(fi)
            fc_l.append(fc)
            fdac.append(1 if c.dac_rounding == "half_up" else 0)
            emin.append(-float(1 << (c.input_bits - 1)))
            emax.append(float((1 << (c.input_bits - 1)) - 1))
            lat = c.latency_cycles
        lat = cfg.latency_ticks if cfg.latency_ticks is not None else lat
        if not (0 <= lat < cfg.ticks_per_period):
            raise SpecError("loop.latency_ticks", f"controller latency {lat} ticks does not fit the period",
                            f"0..{cfg.ticks_per_period - 1}")
        phis.append(_split_zoh(cfg.plant, cfg.period_s, cfg.split_s(lat)))
        for off, arr in ((op_off, ops_l[-1]), (cf_off, coef_l[-1]), (ss_off, ss_l[-1]), (rg_off, regs_l[-1]),
                         (fl_off, flag_l[-1]), (fi_off, fi_l[-1]), (fc_off, fc_l[-1])):
            off.append(off[-1] + arr.shape[0])

    def cat(lst, dt):
        return np.concatenate(lst).astype(dt) if lst else np.zeros(0, dt)

    def idx(lst):
        return np.array(lst, dtype=np.int64)

    return ControllerTables(
        kinds=idx(kinds), op_off=idx(op_off), cf_off=idx(cf_off), ss_off=idx(ss_off), rg_off=idx(rg_off),
        ops_all=np.ascontiguousarray(np.concatenate(ops_l).astype(np.int64).reshape(-1, N_COLS)),
        coef_all=cat(coef_l, np.int64), src_all=cat(src_l, np.int64), align_all=cat(align_l, np.int64),
        ss_all=cat(ss_l, np.int64), regs0_all=cat(regs_l, np.int64), raw_idx=idx(raw_idx), out_idx=idx(out_idx),
        fl_off=idx(fl_off), flag_all=cat(flag_l, np.int64), fi_off=idx(fi_off), fi_all=cat(fi_l, np.int64),
        fc_off=idx(fc_off), fc_all=cat(fc_l, np.float64),
        fdac_round=idx(fdac), err_min=np.array(emin), err_max=np.array(emax),
        phi1_all=np.ascontiguousarray(np.stack([p.phi1 for p in phis])),
        gam1_all=np.ascontiguousarray(np.stack([p.gam1 for p in phis])),
        phi2_all=np.ascontiguousarray(np.stack([p.phi2 for p in phis])),
        gam2_all=np.ascontiguousarray(np.stack([p.gam2 for p in phis])),
        cvec=np.ascontiguousarray(phis[0].c), dfeed=float(phis[0].d),
        qdelay_all=idx([p.delay_periods for p in phis]),
    )


def loop_constants(cfg: LoopConfig) -> LoopConstants:
    """The kernels' scalars of the loop ``cfg`` (unit conversions of its plant and encoder, DAC limits).

    Parameters
    ----------
    cfg : LoopConfig

    Returns
    -------
    LoopConstants
    """
    plant, res_m = cfg.plant, cfg.encoder_resolution_m
    return LoopConstants(in_per_code=plant.input_per_code(cfg.dac_lsb_v), out_to_counts=plant.output_to_counts(res_m),
                         out_to_m=plant.metres_per_output(), inv_res=1.0 / res_m,
                         enc_round=1 if cfg.encoder_rounding == "round" else 0, dac_min=float(cfg.dac_min),
                         dac_max=float(cfg.dac_max), res_m=res_m)


def job_tables(jobs, signals, cidx) -> JobTables:
    """Concatenate the jobs' signals and fault tables.

    Parameters
    ----------
    jobs : sequence of resetfx.emulation.batch.Job
        The batch's jobs (their scenarios' faults and their ``feedback``).
    signals : sequence of Signals
        One per job.
    cidx : sequence of int
        The controller row of each job.

    Returns
    -------
    JobTables
    """
    lens = np.array([s.ref_counts.shape[0] for s in signals], dtype=np.int64)
    # each distinct Signals object once (a job holds a reference to it, not a copy)
    first: dict[int, int] = {}
    distinct = []
    for s in signals:
        if id(s) not in first:
            first[id(s)] = len(distinct)
            distinct.append(s)
    d_at = np.concatenate([[0], np.cumsum([s.ref_counts.shape[0] for s in distinct])]).astype(np.int64)
    gl_l, win_l = [], []
    for j, s in zip(jobs, signals):
        f = j.scenario.faults if isinstance(j.scenario, Scenario) else None
        g, w = f.kernel_tables(s.ref_counts.shape[0]) if f else (np.zeros((0, 2), np.int64), np.zeros((0, 3), np.int64))
        gl_l.append(g)
        win_l.append(w)
    return JobTables(
        cidx=np.array(cidx, dtype=np.int64),
        feedback=np.array([1 if j.feedback else 0 for j in jobs], dtype=np.int64),
        sig_off=np.concatenate([[0], np.cumsum(lens)]).astype(np.int64),
        sig_at=np.array([d_at[first[id(s)]] for s in signals], dtype=np.int64),
        # one copy, not two: the signals are int64 / float64 already (astype copies by default)
        ref_all=np.concatenate([s.ref_counts for s in distinct]).astype(np.int64, copy=False),
        noise_all=np.concatenate([s.noise_m for s in distinct]).astype(np.float64, copy=False),
        dist_all=np.concatenate([s.dist_in for s in distinct]).astype(np.float64, copy=False),
        k_ss=np.array([s.k_ss for s in signals], dtype=np.int64),
        gl_off=np.concatenate([[0], np.cumsum([g.shape[0] for g in gl_l])]).astype(np.int64),
        gl_all=np.ascontiguousarray(np.concatenate(gl_l).astype(np.int64).reshape(-1, 2)),
        win_off=np.concatenate([[0], np.cumsum([w.shape[0] for w in win_l])]).astype(np.int64),
        win_all=np.ascontiguousarray(np.concatenate(win_l).astype(np.int64).reshape(-1, 3)),
    )


def trace_tables(n_samples: int, n_jobs: int, record: bool) -> TraceTables:
    """Zeroed output arrays of a batch.

    Parameters
    ----------
    n_samples : int
        Loop samples of all jobs together (the trace length when ``record``).
    n_jobs : int
        Summary rows.
    record : bool
        Allocate the traces (else they are empty).

    Returns
    -------
    TraceTables
    """
    tn = n_samples if record else 0
    return TraceTables(record=1 if record else 0, tr_y=np.zeros(tn), tr_cnt=np.zeros(tn, dtype=np.int64),
                       tr_e=np.zeros(tn, dtype=np.int64), tr_dac=np.zeros(tn), tr_cmd=np.zeros(tn),
                       tr_res=np.zeros(tn, dtype=np.int64), summ=np.zeros((n_jobs, N_SUMMARY)))


# ---------------------------------------------------------------------------------------------
# Views of one simulation (plain Python for the specialised kernels' driver, compiled for the
# generic kernel: one definition of each slice)
# ---------------------------------------------------------------------------------------------

def _registers(c, ctrl):
    """A fresh register file for controller ``c`` (each simulation starts from the initial values)."""
    return ctrl.regs0_all[ctrl.rg_off[c]:ctrl.rg_off[c + 1]].copy()


def _plant_view(c, ctrl):
    return PlantMatrices(ctrl.phi1_all[c], ctrl.gam1_all[c], ctrl.phi2_all[c], ctrl.gam2_all[c], ctrl.cvec,
                         ctrl.dfeed, ctrl.qdelay_all[c])


def _job_view(s, jobs):
    a = jobs.sig_at[s]
    b = a + (jobs.sig_off[s + 1] - jobs.sig_off[s])
    return JobView(jobs.feedback[s], jobs.ref_all[a:b], jobs.noise_all[a:b], jobs.dist_all[a:b], jobs.k_ss[s],
                   jobs.gl_all[jobs.gl_off[s]:jobs.gl_off[s + 1]], jobs.win_all[jobs.win_off[s]:jobs.win_off[s + 1]])


def _trace_view(s, jobs, out):
    a, b = jobs.sig_off[s], jobs.sig_off[s + 1]
    if out.record != 1:
        a, b = 0, 0
    return TraceView(out.record, out.tr_y[a:b], out.tr_cnt[a:b], out.tr_e[a:b], out.tr_dac[a:b], out.tr_cmd[a:b],
                     out.tr_res[a:b], out.summ[s])


_registers_nb = njit(cache=True)(_registers)
_plant_view_nb = njit(cache=True)(_plant_view)
_job_view_nb = njit(cache=True)(_job_view)
_trace_view_nb = njit(cache=True)(_trace_view)


@njit(cache=True)
def _controller_view(c, ctrl):
    """Controller ``c`` of ``ctrl`` for the generic kernel (only it runs the flat IR or a float controller)."""
    return ControllerView(ctrl.kinds[c], _registers_nb(c, ctrl), ctrl.ops_all[ctrl.op_off[c]:ctrl.op_off[c + 1]],
                          ctrl.coef_all[ctrl.cf_off[c]:ctrl.cf_off[c + 1]],
                          ctrl.src_all[ctrl.cf_off[c]:ctrl.cf_off[c + 1]],
                          ctrl.align_all[ctrl.cf_off[c]:ctrl.cf_off[c + 1]],
                          ctrl.ss_all[ctrl.ss_off[c]:ctrl.ss_off[c + 1]], ctrl.raw_idx[c], ctrl.out_idx[c],
                          ctrl.flag_all[ctrl.fl_off[c]:ctrl.fl_off[c + 1]],
                          ctrl.fi_all[ctrl.fi_off[c]:ctrl.fi_off[c + 1]],
                          ctrl.fc_all[ctrl.fc_off[c]:ctrl.fc_off[c + 1]], ctrl.fdac_round[c], ctrl.err_min[c],
                          ctrl.err_max[c])
