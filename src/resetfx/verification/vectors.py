"""Test vectors for bit-exact verification: integer error-count sequences that every back-end is
driven with (emulator, compiled C, Verilator).

Owns the vector families named in the verification issue: long random inputs over the full input
range, edge cases (zeros, format limits, full-scale steps, a sign flip every sample to exercise the
Zeno guard, inputs that saturate the DAC), and closed-loop traces (added by
:mod:`resetfx.flow.loop_setup`).
All are deterministic functions of their seed.
"""
from __future__ import annotations

import numpy as np

from resetfx.fixedpoint.ir import ControllerIR


def input_limits(ir: ControllerIR) -> tuple[int, int]:
    """Range of the conditioned error input (the raw int32 input saturates into it)."""
    f = next(r for r in ir.registers if r.role == "input").fmt
    return f.min_int, f.max_int


def random_full_range(ir: ControllerIR, n: int, seed: int = 0) -> np.ndarray:
    lo, hi = input_limits(ir)
    rng = np.random.default_rng(seed)
    return rng.integers(lo, hi + 1, size=n, dtype=np.int64)


def random_small(ir: ControllerIR, n: int, seed: int = 0, amplitude: int = 64) -> np.ndarray:
    """Small errors, as in tracking: many zero crossings, hence many resets, little saturation."""
    rng = np.random.default_rng(seed)
    return rng.integers(-amplitude, amplitude + 1, size=n, dtype=np.int64)


def edge_cases(ir: ControllerIR, seed: int = 0) -> np.ndarray:
    """Zeros, limits, steps, alternating signs, beyond-range raw inputs (saturate into the input format)."""
    lo, hi = input_limits(ir)
    rng = np.random.default_rng(seed)
    parts = [
        np.zeros(500, dtype=np.int64),                       # long run of zeros
        np.full(2000, hi, dtype=np.int64),                   # full-scale step: saturates the DAC
        np.full(2000, lo, dtype=np.int64),
        np.zeros(300, dtype=np.int64),
        np.tile(np.array([1, -1], dtype=np.int64), 500),     # sign flip every sample (Zeno guard)
        np.tile(np.array([hi, lo], dtype=np.int64), 300),    # full-scale sign flips
        np.tile(np.array([1, 0, -1, 0], dtype=np.int64), 200),  # exact zeros between crossings
        np.array([2**31 - 1, -(2**31), hi + 1, lo - 1, 0] * 50, dtype=np.int64),  # raw input beyond the format
        rng.integers(-3, 4, size=2000, dtype=np.int64),
        (np.round(hi * np.sin(2 * np.pi * np.arange(4000) / 400.0))).astype(np.int64),
    ]
    return np.concatenate(parts)


def standard_set(ir: ControllerIR, n_random: int, seed: int = 0) -> np.ndarray:
    """Edge cases, then small random (resets), then full-range random (saturation)."""
    half = n_random // 2
    return np.concatenate([edge_cases(ir, seed), random_small(ir, half, seed + 1),
                           random_full_range(ir, n_random - half, seed + 2)])
