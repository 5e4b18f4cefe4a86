"""The SIMD width numba compiles the emulator's kernels for: 512-bit vectors where the CPU has AVX-512.

LLVM tunes Skylake-SP and later Intel server cores to *prefer* 256-bit vectors even though they have
AVX-512 (the ``prefer-256-bit`` tuning flag), so the lane loop of the batched kernel
(:mod:`resetfx.emulation.batch_kernel`) ran 4 int64 lanes per instruction.  With that preference
turned off it runs 8: about a fifth less CPU time per lane-sample on the Xeon this was measured on
(``benchmarks/bench_all.py`` prints the width in use).  The results are the same bits whatever the
width: the kernels hold integer operations and IEEE float64 operations that numba compiles without
fastmath (no FMA contraction, no reassociation), and a vector lane computes exactly what a scalar
does.

numba reads its target features once, when it creates its code generator: at the first ``@njit``
of the process.  :func:`configure` therefore runs when :mod:`resetfx.emulation` is imported, before
any of its kernels is defined; when numba's code generator already exists (another library's
``@njit`` came first), or the user set ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES``, or
:data:`WIDE_ENV` is ``0``, it changes nothing and the kernels use numba's default width.
numba's on-disk cache keys compiled code by the target features, so kernels compiled at either
width never mix.
"""
from __future__ import annotations

import os

#: Environment variable: ``0``/``off`` keeps numba's default vector width.
WIDE_ENV = "RESETFX_WIDE_VECTORS"
#: The LLVM tuning flag that makes AVX-512 cores prefer 256-bit vectors.
_PREFER_256 = "prefer-256-bit"


def _wanted() -> bool:
    return os.environ.get(WIDE_ENV, "").strip().lower() not in ("0", "false", "no", "off")


def configure() -> bool:
    """Ask numba for 512-bit vectors if the CPU has AVX-512 and nothing else decided the target.

    Returns
    -------
    bool
        True when this call set numba's target features (False: numba's default stays).
    """
    if not _wanted():
        return False
    import numba.core.config as ncfg
    from numba.core.registry import cpu_target
    if ncfg.CPU_NAME is not None or ncfg.CPU_FEATURES is not None:
        return False                      # the user chose the target
    if "_toplevel_target_context" in vars(cpu_target):
        return False                      # numba's code generator exists: too late to change it
    from numba.core.codegen import get_host_cpu_features
    features = get_host_cpu_features()
    if "+avx512f" not in features.split(","):
        return False
    ncfg.CPU_FEATURES = f"{features},-{_PREFER_256}"
    return True


def vector_bits() -> int:
    """The int64 vector width (bits) numba's code generator of this process compiles loops for:
    512 when AVX-512 is on without the 256-bit preference, 256 with AVX2 (or AVX-512 preferring
    256), 128 otherwise (a generic x86-64 target: SSE2).

    Returns
    -------
    int
    """
    from numba.core.registry import cpu_target
    cg = cpu_target.target_context.codegen()
    _, cpu, features = cg.magic_tuple()
    flags = set(str(features).split(","))
    if "+avx512f" in flags and f"-{_PREFER_256}" in flags:
        return 512
    if "+avx2" in flags or "+avx512f" in flags or (not features and cpu != "generic"):
        return 256
    return 128


def vector_lanes() -> int:
    """int64 lanes per vector register the kernels are compiled for (at least 4: the batched
    kernel's lane groups are never narrower; see :func:`vector_bits`).

    Returns
    -------
    int
    """
    return max(4, vector_bits() // 64)
