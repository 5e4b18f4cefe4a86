"""The block kinds that named numbers describe: one factory per kind, and building a block from them.

Owns :data:`BLOCK_FACTORIES` (kind -> factory of :mod:`resetfx.model.blocks` and its parameters) and
:func:`block_from_params`, the one way a block is made from a kind and named numbers: the spec's
block tables (:mod:`resetfx.flow.spec_controller`) and the fuzzer's designs
(:mod:`resetfx.verification.fuzz_design`) both go through it.
"""
from __future__ import annotations

from typing import Callable, Mapping

from resetfx.core.errors import SpecError
from resetfx.model.blocks import (Block, LinearBlock, clegg, custom_tf, fore, gain, lag, lead, linear_ss, lowpass,
                                  lowpass2, notch, pi, second_order_lowpass, shaping_filter, sore)

#: The block kinds that named numbers describe, each with its one factory and the factory's numeric
#: parameters in order (a fuzz design's blocks are built through this table; a spec's block tables
#: call the same factories).  Reset kinds also take a ``shaping`` filter.  The parameters are numbers,
#: except those of ``tf`` (coefficient lists) and ``ss`` (matrices).
BLOCK_FACTORIES: dict[str, tuple[Callable[..., Block], tuple[str, ...]]] = {
    "lead": (lead, ("wd_hz", "wt_hz")),
    "lag": (lag, ("wi_hz",)),
    "pi": (pi, ("kp", "wi_hz")),
    "lowpass": (lowpass, ("wf_hz",)),
    "gain": (gain, ("k",)),
    "shaping": (shaping_filter, ("wc_hz", "wf_hz", "a")),
    "tf2": (second_order_lowpass, ("wn_hz", "zeta", "k")),
    "lowpass2": (lowpass2, ("freq_hz", "damping")),
    "notch": (notch, ("freq_hz", "zero_damping", "pole_damping")),
    "tf": (custom_tf, ("num", "den")),
    "ss": (linear_ss, ("A", "B", "C", "D")),
    "fore": (fore, ("wr_hz", "gamma")),
    "clegg": (clegg, ("gamma", "ki")),
    "sore": (sore, ("wn_hz", "zeta", "gamma")),
}
#: Kinds of :data:`BLOCK_FACTORIES` that make a reset element.
RESET_FACTORY_KINDS = ("fore", "clegg", "sore")


def block_from_params(kind: str, name: str, params: Mapping[str, object],
                      shaping: LinearBlock | None = None) -> Block:
    """The block of ``kind`` made by its factory in :data:`BLOCK_FACTORIES`.

    Parameters
    ----------
    kind : str
        A key of :data:`BLOCK_FACTORIES`.
    name : str
        Block name (also the prefix of the fields the factory's errors name).
    params : Mapping[str, float or array_like]
        Exactly the kind's parameters (lists for ``tf`` and ``ss``).
    shaping : LinearBlock or None
        Shaping filter of a reset element; refused for a linear kind.

    Returns
    -------
    Block
        What the factory returns.

    Raises
    ------
    SpecError
        Unknown kind, missing or extra parameters, a shaping filter on a linear kind, or a value the
        factory refuses.
    """
    if kind not in BLOCK_FACTORIES:
        raise SpecError(f"{name}.kind", f"unknown block kind {kind!r}", ", ".join(BLOCK_FACTORIES))
    factory, keys = BLOCK_FACTORIES[kind]
    if set(params) != set(keys):
        raise SpecError(f"{name}.params", f"a {kind} block takes {', '.join(keys)}, got {', '.join(params) or 'none'}",
                        ", ".join(keys))
    kw = {k: params[k] for k in keys}
    if shaping is not None:
        if kind not in RESET_FACTORY_KINDS:
            raise SpecError(f"{name}.shaping", f"a {kind} block has no shaping filter", "shaping on " + ", ".join(RESET_FACTORY_KINDS) + " only")
        kw["shaping"] = shaping
    return factory(**kw, name=name)
