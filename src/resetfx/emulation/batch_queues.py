"""How a batch's jobs of one IR are dealt to the batched kernel: queues, lanes, and the threads' shares.

Owns the lane layout's size (:data:`BLOCK_LANES`), the lane counts a queue may run on
(:data:`LANE_CHOICES`), the model of the kernel's schedule (:func:`lane_steps`: lanes that take the
queue's next run when theirs ends), the lane count that keeps a queue's lanes busiest
(:func:`best_lanes`), the split of an IR's jobs into queues (:func:`queues_of`) and how many queues
each IR of a batch gets so that the threads finish together (:func:`queues_per_ir`).  Pure Python on
run lengths: :mod:`resetfx.emulation.batch_kernel` runs the queues.
"""
from __future__ import annotations

import heapq

import numpy as np

from resetfx.emulation.vector_width import vector_lanes

#: Lanes per block: a multiple of the vector width (4 int64 in 256-bit, 8 in 512-bit registers);
#: more lanes amortise the per-sample work of a block, fewer keep more blocks for the threads.
BLOCK_LANES = 16


#: Lane counts a queue may run on: multiples of the 4 int64 of a 256-bit vector, so no lane loop
#: ends in a scalar remainder; per lane-sample they cost about the same.  With 512-bit vectors
#: (:func:`resetfx.emulation.vector_width.vector_lanes` = 8) the kernel steps lanes in groups of 8
#: and a queue takes 8 or 16 (4 or 12 would step idle lanes).
LANE_CHOICES = (4, 8, 12, 16)


def lane_steps(lens, lanes: int) -> int:
    """Time steps of the batched kernel for runs ``lens`` (in queue order) on ``lanes`` refilling
    lanes: the makespan of list scheduling (each lane takes the next run when its run ends, as the
    kernel does; a run that ends mid-chunk ends the chunk there, so no step is lost).

    Parameters
    ----------
    lens : sequence of int
        Samples per run, in the order they start.
    lanes : int
        Lanes.

    Returns
    -------
    int
    """
    free = [0] * max(1, min(int(lanes), len(lens)))
    for n in lens:
        heapq.heapreplace(free, free[0] + int(n))
    return max(free) if len(lens) else 0


def best_lanes(lens, most: int = BLOCK_LANES, granule: int = LANE_CHOICES[0]) -> int:
    """The lane count of :data:`LANE_CHOICES` (at most ``most``, a multiple of ``granule``: the lanes
    the kernel steps together) that keeps lanes busiest for runs ``lens`` (queue order), the larger
    on a tie; ``granule`` runs or fewer get one lane each.

    Parameters
    ----------
    lens : sequence of int
        Samples per run, in the order they start.
    most : int
        Largest lane count allowed.
    granule : int
        The kernel's lane group (:func:`resetfx.emulation.vector_width.vector_lanes`): 4 or 8.

    Returns
    -------
    int
    """
    n = len(lens)
    choices = [c for c in LANE_CHOICES if c <= most and c % int(granule) == 0]
    if n <= max(int(granule), LANE_CHOICES[0]) or not choices:
        return max(1, min(n, int(most)))
    total = float(sum(int(x) for x in lens))
    best, best_busy = choices[0], -1.0
    for lanes in choices:
        busy = total / (lanes * max(1, lane_steps(lens, lanes)))
        if busy >= best_busy - 1e-12:
            best, best_busy = lanes, busy
    return best


def stepped_lanes(lanes: int) -> int:
    """Lanes the kernel steps for a queue on ``lanes`` lanes: whole vectors
    (:func:`resetfx.emulation.vector_width.vector_lanes`), so a queue of 5 jobs costs 8 lanes with
    512-bit vectors, and splitting it into queues of 3 and 2 costs twice that.

    Parameters
    ----------
    lanes : int
        Lanes the queue runs on.

    Returns
    -------
    int
    """
    v = vector_lanes()
    return min(BLOCK_LANES, -(-max(1, int(lanes)) // v) * v)


def queues_of(jobs: np.ndarray, lens: np.ndarray, n_queues: int = 1, lanes: int = BLOCK_LANES) -> list[tuple]:
    """Split ``jobs`` (indices) into at most ``n_queues`` queues for lanes that refill: each queue
    sorted longest first (the last runs to start, those the lanes drain on, are the shortest),
    dealt in turn so the queues hold similar work, each on the lane count (:func:`best_lanes`, at
    most ``lanes``) that keeps its lanes busiest.

    Parameters
    ----------
    jobs : numpy.ndarray
        Job indices (int64).
    lens : numpy.ndarray
        Samples of each of ``jobs``.
    n_queues : int
        How many queues (threads that share the IR's work); fewer when there are fewer jobs.
    lanes : int
        Most lanes per queue (at most :data:`BLOCK_LANES`).

    Returns
    -------
    list of tuple
        ``(queue, lanes, work)`` per queue: job indices (int64) in the order they start, lanes, and
        the lane-samples it will step (its cost: whole vectors of lanes, :func:`stepped_lanes`);
        the costliest first.
    """
    if not 1 <= int(lanes) <= BLOCK_LANES:
        raise ValueError(f"lanes {lanes} outside 1..{BLOCK_LANES}")
    lens = np.asarray(lens, dtype=np.int64)
    perm = np.argsort(-lens, kind="stable")
    order = np.asarray(jobs, dtype=np.int64)[perm]
    sorted_lens = lens[perm]
    q = max(1, min(int(n_queues), order.shape[0]))
    out = []
    for i in range(q):
        part = sorted_lens[i::q].tolist()
        n_l = best_lanes(part, int(lanes), vector_lanes())
        out.append((order[i::q], n_l, stepped_lanes(n_l) * lane_steps(part, n_l)))
    out.sort(key=lambda t: -t[2])
    return out


def makespan(work, threads: int) -> float:
    """The longest thread's work when tasks of ``work`` are taken in order of decreasing work by
    ``threads`` threads, each taking the next task when it is free (what
    :func:`resetfx.emulation.batch_kernel.run_blocks` does).

    Parameters
    ----------
    work : sequence of float
        Work per task.
    threads : int
        Threads.

    Returns
    -------
    float
    """
    free = [0.0] * max(1, int(threads))
    for w in sorted((float(x) for x in work), reverse=True):
        heapq.heapreplace(free, free[0] + w)
    return max(free)


def queues_per_ir(work: np.ndarray, threads: int, tasks_of=None) -> np.ndarray:
    """How many queues each IR's jobs form when a batch of IRs with ``work`` samples each shares
    ``threads`` threads: one (all its jobs on one set of lanes: the busiest) unless splitting the
    IR into one queue per thread shortens the batch (:func:`makespan`).  IRs are tried from the
    least work up, so the pieces that even out the threads are the small ones (an IR that holds
    more than a thread's share is split: that shortens the batch).  (With one queue per IR unless it
    exceeded a share,
    the paper's tables, seven IRs of 3.2, 1.6 and 0.8 M samples, left one thread idle 6 % of the batch.)

    Parameters
    ----------
    work : numpy.ndarray
        Samples per IR.
    threads : int
        Threads.
    tasks_of : callable, optional
        ``tasks_of(i, n)``: the costs of the ``n`` queues IR ``i`` forms (what :func:`queues_of`
        returns as work: whole vectors of lanes).  Default: ``n`` equal shares of ``work[i]``.

    Returns
    -------
    numpy.ndarray
        int64, one count per IR.
    """
    work = np.asarray(work, dtype=np.float64)
    t = max(1, int(threads))
    q = np.ones(work.shape[0], dtype=np.int64)
    if t == 1 or work.shape[0] == 0:
        return q
    if tasks_of is None:
        def tasks_of(i, n):
            return [work[i] / n] * n
    memo: dict = {}

    def span(qs):
        costs = []
        for i, n in enumerate(qs.tolist()):
            if (i, n) not in memo:
                memo[(i, n)] = [float(c) for c in tasks_of(i, int(n))]
            costs += memo[(i, n)]
        return makespan(costs, t)

    best = span(q)
    for i in np.argsort(work, kind="stable").tolist():
        q[i] = t
        m = span(q)
        if m < best * (1 - 1e-9):
            best = m
        else:
            q[i] = 1
    return q
