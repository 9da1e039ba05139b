"""MuJoCo's C functions, callable from numba-compiled code.

The MuJoCo wheel ships ``libmujoco``; the Python bindings already use it, and its
symbols are made visible to numba's linker here, so compiled code calls ``mj_step``,
``mj_inverse``, ``mj_inverseSkip`` and ``mj_getState`` directly on the
``mjModel``/``mjData`` behind :class:`mujoco.MjModel`/:class:`mujoco.MjData` (pass their
``_address``). The calls are resolved by name, which lets numba cache the compiled
functions on disk.

Unlike the bindings, which turn a MuJoCo error (``mju_error``, e.g. an invalid model
option) into :class:`mujoco.FatalError`, a MuJoCo error inside compiled code ends the
process with MuJoCo's message; the scenes here are compiled and checked by the
bindings first, and MuJoCo's warnings (unstable state, full buffers) are not errors.
"""

from __future__ import annotations

import glob
import os

import llvmlite.binding as llvm
import mujoco
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

#: the library's file name in the mujoco wheels (Linux, macOS, Windows)
_LIBRARY_PATTERNS = ("libmujoco.so.{v}", "libmujoco*.so*", "libmujoco*.dylib", "mujoco*.dll")


def _library() -> str:
    folder = os.path.dirname(mujoco.__file__)
    for pattern in _LIBRARY_PATTERNS:
        found = sorted(glob.glob(os.path.join(folder, pattern.format(v=mujoco.__version__))))
        if found:
            return found[0]
    raise ImportError(f"the MuJoCo library was not found in the mujoco package ({folder})")


llvm.load_library_permanently(_library())

_I64 = ir.IntType(64)


def _model_data_call(name: str):  # type: ignore[no-untyped-def]
    """``void name(const mjModel*, mjData*)`` taking the two addresses as uint64."""

    @intrinsic
    def call(typingctx, model, data):  # type: ignore[no-untyped-def]
        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            fnty = ir.FunctionType(ir.VoidType(), [_I64, _I64])
            builder.call(cgutils.get_or_insert_function(builder.module, fnty, name), args)
            return context.get_dummy_value()

        return types.void(types.uint64, types.uint64), codegen

    return call


#: ``mj_step(m, d)``: one physics step
mj_step = _model_data_call("mj_step")
#: ``mj_inverse(m, d)``: inverse dynamics, result in ``qfrc_inverse``
mj_inverse = _model_data_call("mj_inverse")
#: ``mj_fwdPosition(m, d)``: the position stage (kinematics, tendons' lengths and Jacobians)
mj_fwd_position = _model_data_call("mj_fwdPosition")


@intrinsic
def mj_inverse_skip(typingctx, model, data, skipstage, skipsensor):  # type: ignore[no-untyped-def]
    """``mj_inverseSkip(m, d, skipstage, skipsensor)``: inverse dynamics that takes the
    stages before ``skipstage`` (an ``mjtStage``) as computed already for ``d``'s state."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [_I64, _I64, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "mj_inverseSkip")
        m, d, stage, sensor = args
        builder.call(fn, [m, d, builder.trunc(stage, i32), builder.trunc(sensor, i32)])
        return context.get_dummy_value()

    return types.void(types.uint64, types.uint64, types.int64, types.int64), codegen


@intrinsic
def mj_get_state(typingctx, model, data, state, spec):  # type: ignore[no-untyped-def]
    """``mj_getState(m, d, state, spec)``; ``state`` is the address of a float64 row."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [_I64, _I64, _I64, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "mj_getState")
        m, d, s, k = args
        builder.call(fn, [m, d, s, builder.trunc(k, i32)])
        return context.get_dummy_value()

    return types.void(types.uint64, types.uint64, types.uint64, types.int64), codegen


_F64 = ir.DoubleType()


@intrinsic
def mju_muscle_gain(typingctx, length, vel, lengthrange, acc0, prm):  # type: ignore[no-untyped-def]
    """``mju_muscleGain(len, vel, lengthrange, acc0, prm)``: MuJoCo's active muscle gain;
    ``lengthrange`` and ``prm`` are the addresses of float64 rows."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        fnty = ir.FunctionType(_F64, [_F64, _F64, _I64, _F64, _I64])
        return builder.call(
            cgutils.get_or_insert_function(builder.module, fnty, "mju_muscleGain"), args
        )

    sig = types.float64(types.float64, types.float64, types.uint64, types.float64, types.uint64)
    return sig, codegen


@intrinsic
def mju_muscle_bias(typingctx, length, lengthrange, acc0, prm):  # type: ignore[no-untyped-def]
    """``mju_muscleBias(len, lengthrange, acc0, prm)``: MuJoCo's passive muscle force;
    ``lengthrange`` and ``prm`` are the addresses of float64 rows."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        fnty = ir.FunctionType(_F64, [_F64, _I64, _F64, _I64])
        return builder.call(
            cgutils.get_or_insert_function(builder.module, fnty, "mju_muscleBias"), args
        )

    return types.float64(types.float64, types.uint64, types.float64, types.uint64), codegen
