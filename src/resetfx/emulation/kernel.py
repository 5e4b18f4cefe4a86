"""The generic closed-loop kernel and the drivers of both kernels over a batch.

Owns:

* :func:`_sim_one`, one closed-loop simulation with any controller: the fixed-point IR through the
  flat-array interpreter :func:`resetfx.emulation.emulate.controller_sample_nb`, or a float64
  controller (:func:`resetfx.emulation.float_controller._float_ctrl_step`) with the identical plant,
  encoder and DAC, for float-versus-fixed comparisons; built from the loop's building blocks
  (:mod:`resetfx.emulation.loop_blocks`, whose docstring gives the timeline);
* :func:`run_generic`, the generic kernel over the jobs of a batch, and :func:`run_fast`, the
  kernels specialised per IR (``sim`` of :func:`resetfx.emulation.emulate.fast_kernel`'s module,
  rendered from ``templates/python/kernel.py.j2``: the same loop with the IR's schedule inlined
  straight-line, 3-4 times faster) over the jobs of a batch; both release the GIL and spread the
  jobs over one Python thread per numba thread.  (Not ``numba.prange``: a parallel loop cannot
  take the named tuples of arrays the kernels' arguments are.)

Both take their arguments as one :class:`resetfx.emulation.kernel_args.BatchArgs` and give each
simulation the same views of it (:mod:`resetfx.emulation.kernel_args`), so they are bit-identical.

numba's on-disk cache keys a compiled function by its own file only: after editing a module whose
njit code these kernels call (loop_blocks, kernel_args, float_controller, emulate), clear the
``__pycache__`` entries of this module (``kernel.*.nbi``/``.nbc``) or numba may load the old code.
The specialised kernels do not have this problem (their source names a hash of those modules,
:func:`resetfx.emulation.kernel_source.dependency_fingerprint`).  (Last such edits: the encoder
latch's clamp before its floor, ``loop_blocks._encoder_count``, and the jobs' shared signals,
``kernel_args.JobTables.sig_at``; this note changed with them so that the stamp numba checks
changed too.)
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit

from resetfx.emulation.batch_kernel import sim_entry
from resetfx.emulation.emulate import controller_sample_nb
from resetfx.emulation.float_controller import _float_ctrl_rest, _float_ctrl_step
from resetfx.emulation.kernel_args import (BatchArgs, _controller_view, _job_view, _job_view_nb, _plant_view,
                                           _plant_view_nb, _registers, _trace_view, _trace_view_nb)
from resetfx.emulation.loop_blocks import (_code_at, _code_history, _dac_output, _glitches_at, _latch, _loop_error,
                                           _plant_step, _push_code, _record_sample, _ring_next, _stats_finish,
                                           _stats_init, _stats_sample)


@njit(cache=True)
def _sim_one(ctl, plant, hw, job, tr):
    """One closed-loop simulation (:mod:`resetfx.emulation.loop_blocks` for the timeline) with any
    controller: ``ctl.kind`` 0: fixed-point IR (generic interpreter), 1: float64 controller.
    Arguments: the views of :mod:`resetfx.emulation.kernel_args` (``ControllerView``,
    ``PlantMatrices``, ``LoopConstants``, ``JobView``, ``TraceView``)."""
    # Unpacked once, here: an array read out of a tuple inside the loop would cost a reference
    # count increment and decrement per access (measured: the kernels ran 30-45 % slower).
    kind, regs, ops, coef, src, align, step_start, raw_idx, out_idx, flag_idx, fi, fc, fdac_round, err_min, \
        err_max = ctl
    phi1, gam1, phi2, gam2, cvec, dfeed, qdelay = plant
    in_per_code, out_to_counts, out_to_m, inv_res, enc_round, dac_min, dac_max, res_m = hw
    feedback, ref, noise_m, dist, k_ss, glitches, windows = job
    record, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res, summ = tr
    n = phi1.shape[0]
    x = np.zeros(n)
    xm = np.zeros(n)
    st = _stats_init()
    res = np.zeros((ops.shape[0], 2), dtype=np.int64)
    ovf = np.zeros(ops.shape[0], dtype=np.int64)
    nb = fi[0]
    fx, fxs, psign, preset, tmp = _float_ctrl_rest(fi)
    code_prev = 0.0
    if kind == 0:
        code_prev = float(regs[out_idx])
    hist = _code_history(qdelay, code_prev)
    pos = 0
    m_hist = hist.shape[0]
    diverged = 0.0
    enc_off = 0
    gp = 0
    wp = 0
    for k in range(ref.shape[0]):
        dk = dist[k]
        # ---- tick 0: sample the plant output and latch the encoder; the error in counts
        gp, enc_off = _glitches_at(glitches, gp, k, enc_off)
        u_old = _code_at(hist, pos)
        y, cnt, finite = _latch(x, cvec, dfeed, u_old, in_per_code, dk, out_to_counts, noise_m[k], inv_res,
                                enc_round, enc_off)
        if not finite:
            diverged = 1.0
            break
        e = _loop_error(ref[k], cnt, feedback)
        # ---- controller
        fired = 0
        if kind == 0:
            regs[raw_idx] = e
            controller_sample_nb(regs, res, ops, coef, src, align, step_start, ovf)
            cmd = float(regs[out_idx])
            for j in range(flag_idx.shape[0]):
                fired += regs[flag_idx[j]]
        else:
            ef = float(e)
            if ef > err_max:
                ef = err_max
            elif ef < err_min:
                ef = err_min
            uf, fired = _float_ctrl_step(ef, fi, fc, fx, fxs, psign, preset, tmp)
            if fdac_round == 1:
                uf = math.floor(uf + 0.5)
            if uf > dac_max:
                uf = dac_max
            elif uf < dac_min:
                uf = dac_min
            elif not (uf == uf):
                uf = 0.0
            cmd = uf
        # ---- tick L: the DAC puts out the new code (unless a DAC fault holds or forces it)
        wp, code = _dac_output(windows, wp, k, cmd, code_prev, dac_min, dac_max)
        # ---- plant: previous code on [0, L), new code on [L, N) (with an input delay of q T + r - L:
        # u[k-q-1] on [0, r), u[k-q] on [r, N))
        u_new = _push_code(hist, pos, code)
        _plant_step(x, xm, phi1, gam1, phi2, gam2, u_old * in_per_code + dk, u_new * in_per_code + dk)
        st = _stats_sample(st, k, k_ss, e, code, y, ref[k], out_to_m, res_m, fired, dac_min, dac_max)
        if record == 1:
            _record_sample(k, y, out_to_m, cnt, e, code, cmd, fired, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res)
        code_prev = code
        pos = _ring_next(pos, m_hist)
    _stats_finish(st, ovf.sum(), diverged, summ)



@njit(cache=True, nogil=True)
def _run_job(s, a):
    """Job ``s`` of the batch ``a`` (a BatchArgs) in the generic kernel (releases the GIL)."""
    c = a.jobs.cidx[s]
    _sim_one(_controller_view(c, a.ctrl), _plant_view_nb(c, a.ctrl), a.hw, _job_view_nb(s, a.jobs),
             _trace_view_nb(s, a.jobs, a.out))


def _run_jobs(order: np.ndarray, one, parallel: bool) -> None:
    """``one(s)`` for every job ``s`` of ``order``: one Python thread per numba thread when
    ``parallel`` (the kernels release the GIL; jobs are handed out one at a time, longest first,
    because they differ in length), else in order on this thread."""
    n_threads = numba.get_num_threads() if parallel else 1
    if n_threads > 1 and order.shape[0] > 1:
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=min(n_threads, order.shape[0])) as pool:
            for _ in pool.map(one, order.tolist()):
                pass
    else:
        for s in order.tolist():
            one(s)


def run_generic(order: np.ndarray, args: BatchArgs, parallel: bool) -> None:
    """Run the jobs ``order`` of ``args`` in the generic kernel.

    Parameters
    ----------
    order : numpy.ndarray
        Jobs to run (int64 job indices, longest first).
    args : BatchArgs
        The batch; summaries (and traces) land in ``args.out``.
    parallel : bool
        Spread the jobs over threads (as many as numba's).
    """
    _run_jobs(order, lambda s: _run_job(s, args), parallel)


def job_entries(order: np.ndarray, args: BatchArgs) -> list[str]:
    """Where each job of ``order`` runs when its IR is specialised
    (:func:`resetfx.emulation.batch_kernel.sim_entry`: by its plant order, faults and traces).

    Parameters
    ----------
    order : numpy.ndarray
        Job indices.
    args : BatchArgs
        The batch.

    Returns
    -------
    list of str
        ``"sim_fixed"`` or ``"sim"``, one per job of ``order``.
    """
    jobs = args.jobs
    faults = (np.diff(jobs.gl_off) > 0) | (np.diff(jobs.win_off) > 0)
    record = args.out.record == 1
    return [sim_entry(args.ctrl.phi1_all[int(jobs.cidx[s])].shape[0], bool(faults[s]), record)
            for s in order.tolist()]


def run_fast(order: np.ndarray, args: BatchArgs, kernels: dict, parallel: bool, fixed: dict | None = None) -> set:
    """Run the jobs ``order`` of ``args`` in the kernels specialised for their IRs: ``sim_fixed`` of
    the IR's batched-kernel module (``fixed``) for the jobs :func:`job_entries` sends there, the
    specialised kernel's ``sim`` for the others (faults, traces, or no ``fixed`` module).

    Parameters
    ----------
    order : numpy.ndarray
        Jobs to run (int64 job indices, longest first); each job's controller has a kernel.
    args : BatchArgs
        The batch; summaries (and traces) land in ``args.out``.
    kernels : dict
        :class:`resetfx.emulation.emulate.FastKernel` per controller row.
    parallel : bool
        Spread the jobs over threads (as many as numba's).
    fixed : dict, optional
        :class:`resetfx.emulation.batch_kernel.BatchKernel` per controller row (its ``sim_fixed``).

    Returns
    -------
    set
        ``(controller row, "sim_fixed" or "sim")`` for what ran.
    """
    fixed = fixed or {}
    plan = {}
    for s, e in zip(order.tolist(), job_entries(order, args)):
        c = int(args.jobs.cidx[s])
        e = e if c in fixed else "sim"
        plan[s] = (c, e, fixed[c].module.sim_fixed if e == "sim_fixed" else kernels[c].sim)

    def one(s):
        c, _, fn = plan[s]
        fn(_registers(c, args.ctrl), _plant_view(c, args.ctrl), args.hw, _job_view(s, args.jobs),
           _trace_view(s, args.jobs, args.out))

    _run_jobs(order, one, parallel)
    return {(c, e) for c, e, _ in plan.values()}
