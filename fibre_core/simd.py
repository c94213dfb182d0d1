"""Four float64 lanes as one machine vector in numba code: the type ``f64x4`` (an LLVM
``<4 x double>``) and its operations (issue 14).

numba compiles scalar code: its loop vectoriser cannot vectorise a chain's block sweep
(each cell depends on the one before) and its SLP vectoriser, which would pack four
chains' identical scalar operations into one vector, is off by default since numba 0.57
for miscompilations (numba PR 8852, issues 8681 and 8705). These intrinsics state the
vector operations explicitly instead, for one function at a time, with no global
compiler setting: four chains of equal length advance through one sweep side by side,
one chain per lane.

Each operation is the IEEE operation of each lane (``fadd``, ``fsub``, ``fmul``, ``fdiv``,
``fneg``, without fast-math flags: no contraction to fused multiply-adds, no
reassociation), so a lane computes bit for bit what the scalar code computes with the
same operations in the same order (``tests/test_chain_lanes.py``).

Loads and stores take a C-contiguous float64 array whose last axis holds the four lanes
(``(..., 4)``, the lane index innermost); the other indices are not wrapped (no negative
indices) and not bounds-checked.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, models, register_model

#: Number of lanes.
LANES = 4

_VEC = ir.VectorType(ir.DoubleType(), LANES)


class F64x4(types.Type):
    """Four float64 lanes (numba type)."""

    def __init__(self):
        super().__init__(name="f64x4")


f64x4 = F64x4()


@register_model(F64x4)
class _F64x4Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VEC)


def _is_vec(*args):
    return all(isinstance(a, F64x4) for a in args)


def _lane_array(ary, ndim):
    return (
        isinstance(ary, types.Array)
        and ary.dtype == types.float64
        and ary.ndim == ndim
        and ary.layout == "C"
    )


def _binary(name, instruction, doc):
    """The lane-by-lane intrinsic ``name(a, b)`` of the LLVM ``instruction``."""

    def typer(typingctx, a, b):
        if _is_vec(a, b):
            return f64x4(a, b), lambda ctx, bld, sig, args: getattr(bld, instruction)(*args)

    typer.__name__ = typer.__qualname__ = name
    typer.__doc__ = doc
    return intrinsic(typer)


vadd = _binary("vadd", "fadd", "``a + b`` lane by lane.")
vsub = _binary("vsub", "fsub", "``a - b`` lane by lane.")
vmul = _binary("vmul", "fmul", "``a * b`` lane by lane.")
vdiv = _binary("vdiv", "fdiv", "``a / b`` lane by lane (IEEE: no exception on a zero divisor).")


@intrinsic
def vneg(typingctx, a):
    """``-a`` lane by lane (the sign flipped, as numba's scalar ``-x``)."""
    if _is_vec(a):
        return f64x4(a), lambda ctx, bld, sig, args: bld.fneg(args[0])


@intrinsic
def splat(typingctx, x):
    """``x`` (a real number) in every lane."""
    if isinstance(x, (types.Float, types.Integer)):

        def codegen(context, builder, sig, args):
            v = context.cast(builder, args[0], sig.args[0], types.float64)
            out = ir.Constant(_VEC, ir.Undefined)
            for lane in range(LANES):
                out = builder.insert_element(out, v, ir.Constant(ir.IntType(32), lane))
            return out

        return f64x4(x), codegen


@intrinsic
def lane(typingctx, v, k):
    """Lane ``k`` of ``v`` (float64)."""
    if _is_vec(v) and isinstance(k, types.Integer):

        def codegen(context, builder, sig, args):
            return builder.extract_element(args[0], args[1])

        return types.float64(v, k), codegen


def _pointer(context, builder, aryty, ary_val, index_types, index_vals):
    """``<4 x double>*`` to ``ary[indices..., 0]``."""
    ary = context.make_array(aryty)(context, builder, ary_val)
    pairs = zip(index_vals, index_types, strict=True)
    inds = [context.cast(builder, v, t, types.intp) for v, t in pairs]
    inds.append(context.get_constant(types.intp, 0))
    ptr = cgutils.get_item_pointer(context, builder, aryty, ary, inds, wraparound=False)
    return builder.bitcast(ptr, _VEC.as_pointer())


@intrinsic
def load2(typingctx, ary, i):
    """``ary[i, :]`` of a ``(m, 4)`` array as lanes."""
    if _lane_array(ary, 2) and isinstance(i, types.Integer):

        def codegen(context, builder, sig, args):
            ptr = _pointer(context, builder, sig.args[0], args[0], sig.args[1:], args[1:])
            return builder.load(ptr, align=8)

        return f64x4(ary, i), codegen


@intrinsic
def load3(typingctx, ary, i, c):
    """``ary[i, c, :]`` of a ``(m, k, 4)`` array as lanes."""
    if _lane_array(ary, 3) and isinstance(i, types.Integer) and isinstance(c, types.Integer):

        def codegen(context, builder, sig, args):
            ptr = _pointer(context, builder, sig.args[0], args[0], sig.args[1:], args[1:])
            return builder.load(ptr, align=8)

        return f64x4(ary, i, c), codegen


@intrinsic
def store2(typingctx, ary, i, v):
    """``ary[i, :] = v`` of a ``(m, 4)`` array."""
    if _lane_array(ary, 2) and isinstance(i, types.Integer) and _is_vec(v):

        def codegen(context, builder, sig, args):
            ptr = _pointer(context, builder, sig.args[0], args[0], sig.args[1:2], args[1:2])
            builder.store(args[2], ptr, align=8)
            return context.get_dummy_value()

        return types.none(ary, i, v), codegen


@intrinsic
def store3(typingctx, ary, i, c, v):
    """``ary[i, c, :] = v`` of a ``(m, k, 4)`` array."""
    if (
        _lane_array(ary, 3)
        and isinstance(i, types.Integer)
        and isinstance(c, types.Integer)
        and _is_vec(v)
    ):

        def codegen(context, builder, sig, args):
            ptr = _pointer(context, builder, sig.args[0], args[0], sig.args[1:3], args[1:3])
            builder.store(args[3], ptr, align=8)
            return context.get_dummy_value()

        return types.none(ary, i, c, v), codegen
