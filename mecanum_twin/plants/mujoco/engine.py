"""MuJoCo's C step called from compiled code: :func:`mj_step` and a clock (:func:`now`) for the engine's time.

The compiled twin loop (:mod:`mecanum_twin.plants.mujoco.kernels`) steps each run's ``mjData`` with MuJoCo's own
``mj_step``, the function ``mujoco.batch.Batch`` calls per state row (bit-identical to a loop over one MjData
per simulation, MuJoCo's batch documentation says; tests/test_kernels_twin.py checks it for the twin). The
call is a direct call of the symbol in the ``libmujoco`` the ``mujoco`` package ships, loaded into the
process's symbol table here at import, so numba's cache keeps the compiled code (a function pointer baked in
as a constant would not be cacheable) and resolves the symbol again in each process.

Pointers travel as ``uint64`` addresses (``MjModel._address``, ``MjData._address``, ``ndarray.ctypes.data``),
so one compiled function serves any batch size; :func:`f64_array` views an address as a float64 array.
"""
from __future__ import annotations

import glob
import os

import mujoco
import numba
from llvmlite import binding as _llvm
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _library() -> str:
    """The ``libmujoco`` shared library of the imported ``mujoco`` package (the one its bindings use)."""
    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    if not found:
        raise ImportError(f"no libmujoco.so* beside {mujoco.__file__}: the compiled twin needs MuJoCo's C library")
    return found[-1]


_llvm.load_library_permanently(_library())
_VOIDP = ir.IntType(8).as_pointer()


@intrinsic
def mj_step(typingctx, m, d):
    """``mj_step(m, d)`` of the model and data at addresses ``m``, ``d`` (uint64)."""
    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.VoidType(), [_VOIDP, _VOIDP])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "mj_step")
        builder.call(fn, [builder.inttoptr(a, _VOIDP) for a in args])
        return context.get_dummy_value()
    return types.void(types.uint64, types.uint64), codegen


@intrinsic
def _f64_pointer(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.DoubleType().as_pointer())
    return types.CPointer(types.float64)(types.uint64), codegen


@numba.extending.register_jitable
def f64_array(addr, n):
    """The ``n`` float64 at address ``addr`` as a writable 1-d array (no copy)."""
    return numba.carray(_f64_pointer(addr), (n,))


_CLOCK_MONOTONIC = 1     # Linux's: the clock Python's time.perf_counter reads there


@intrinsic
def now(typingctx):
    """Seconds on the monotonic clock (``clock_gettime(CLOCK_MONOTONIC)``, as ``time.perf_counter``)."""
    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        ts_type = ir.LiteralStructType([i64, i64])
        ts = cgutils.alloca_once(builder, ts_type)
        fnty = ir.FunctionType(ir.IntType(32), [ir.IntType(32), ts_type.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        builder.call(fn, [ir.Constant(ir.IntType(32), _CLOCK_MONOTONIC), ts])
        sec = builder.sitofp(builder.load(cgutils.gep_inbounds(builder, ts, 0, 0)), ir.DoubleType())
        nsec = builder.sitofp(builder.load(cgutils.gep_inbounds(builder, ts, 0, 1)), ir.DoubleType())
        return builder.fadd(sec, builder.fmul(nsec, ir.Constant(ir.DoubleType(), 1e-9)))
    return types.float64(), codegen
