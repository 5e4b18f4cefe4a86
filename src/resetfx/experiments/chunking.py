"""How a study too large for one batch is split into batches: whole IRs where they fit.

Owns :func:`chunk_jobs`, the split :func:`resetfx.experiments.paper.run_jobs` uses when a study's
closed-loop runs would not fit in half the memory budget in one batch
(:func:`resetfx.core.budget.loop_batch_bytes`).  The batched kernel advances the runs of one IR
together on its lanes, refilling a lane from that IR's queue when its run ends, so an IR's runs are
cheapest in one batch: split across batches, each part drains on its own lanes (the paper's tables
in two interleaved chunks left their Table VI IRs, five runs each, on 2-3 of 8 lanes; 63 % of the
lanes stepped were busy).  So whole IRs are dealt to the batches, largest first, each to the batch
with the least work that has room, or to a batch of its own when none has; only an IR larger than
a batch's room is dealt run by run, longest first.  Every batch stays within its room (a run larger than the room gets a batch of its own, which
:func:`resetfx.emulation.batch.run_batch` then judges), and every run is in exactly one batch.
Which runs share a batch never changes a result: each run's bits are its own.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["chunk_jobs"]


def chunk_jobs(controllers: Sequence, lens: Sequence[int], n_chunks: int, room: int) -> list[np.ndarray]:
    """Job indices per batch: whole IRs where they fit (module docstring).

    Parameters
    ----------
    controllers : sequence
        Each job's controller (jobs of one IR share the object; compared by identity).
    lens : sequence of int
        Samples of each job.
    n_chunks : int
        Batches to start with (at least one; more are opened when the runs do not fit).
    room : int
        Samples one batch may hold.

    Returns
    -------
    list of numpy.ndarray
        Sorted int64 job indices per batch, none empty, in the order the batches were opened.
    """
    lens = [int(n) for n in lens]
    groups: dict[int, list[int]] = {}
    for i, c in enumerate(controllers):
        groups.setdefault(id(c), []).append(i)
    bins: list[list[int]] = [[] for _ in range(max(1, int(n_chunks)))]
    load = [0] * len(bins)

    def least_loaded_with_room(n: int) -> int | None:
        fits = [(load[b], b) for b in range(len(bins)) if load[b] + n <= room]
        return min(fits)[1] if fits else None

    def put(b: int, idx: list[int], n: int) -> None:
        bins[b].extend(idx)
        load[b] += n

    # largest IR first (ties: first seen), as longest-processing-time scheduling deals them
    order = sorted(groups.values(), key=lambda g: (-sum(lens[i] for i in g), g[0]))
    for g in order:
        n = sum(lens[i] for i in g)
        b = least_loaded_with_room(n)
        if b is None and n <= room:
            # a batch more rather than an IR split: the batches' count costs nothing, a split IR
            # drains on the lanes of each part
            bins.append([])
            load.append(0)
            b = len(bins) - 1
        if b is not None:
            put(b, g, n)
            continue
        for i in sorted(g, key=lambda i: (-lens[i], i)):       # too large whole: run by run
            b = least_loaded_with_room(lens[i])
            if b is None:
                bins.append([])
                load.append(0)
                b = len(bins) - 1
            put(b, [i], lens[i])
    return [np.array(sorted(b), dtype=np.int64) for b in bins if b]
