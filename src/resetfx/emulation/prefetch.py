"""A cache hint for numba kernels: ``prefetch(array, index)`` asks the CPU to bring a line into cache.

The batched kernel (``templates/python/batch_kernel.py.j2``) streams the signals of up to sixteen
runs at once, three arrays each: too many streams for the hardware prefetchers, so every chunk of
samples it transposed came from DRAM while the core waited.  It now asks for each lane's next chunk
while it computes the current one (``llvm.prefetch``, a read into L2).

A prefetch has no effect on any value: it is a hint the CPU may ignore, it never faults (x86 drops a
prefetch of an unmapped address), and it writes nothing, so the kernels stay bit-identical with or
without it.  Indices are not bounds-checked here; the kernel clamps them to the run it reads.
"""
from __future__ import annotations

from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

#: llvm.prefetch locality: 2 keeps the line in L2 (and L3), not L1: the sixteen lanes' next chunks
#: (3 x 512 bytes each) would not fit in L1 beside the chunk being computed.
_LOCALITY = 2


@intrinsic
def prefetch(typingctx, arr, idx):
    """Hint: element ``idx`` of the contiguous 1-d ``arr`` will be read soon (no bounds check, no effect
    on values)."""
    if not isinstance(arr, types.Array) or arr.ndim != 1 or not isinstance(idx, types.Integer):
        return None
    sig = types.void(arr, idx)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = builder.gep(ary.data, [context.cast(builder, args[1], signature.args[1], types.int64)])
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        # (address, 0 = read, locality, 1 = data cache)
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(_LOCALITY), i32(1)])
        return context.get_dummy_value()

    return sig, codegen
