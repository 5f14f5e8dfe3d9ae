"""The kernel index: how jitted code reaches a kernel's shape, and the two kernel
evaluations the engines call through it (``pair_table``, ``shape_eval``).

Contract
--------
Jitted code reaches the shape of a kernel in its dimension through ``Kernel.index``, a
``KernelIndex``: the shape's position in ``sphconv.kernels.shapes.SHAPES`` (in 1D, the
kernel's position in ``sphconv.KERNELS``).  Numba cannot cache code that takes jitted
functions as arguments across processes, so the index is what passes: an int to Python;
to Numba one type for every kernel, passed as the machine address of the kernel code
compiled for that shape alone (``kernel_code``, compiled for the index as a literal).
So a routine is compiled once for all kernels with no kernel's code in it, and each
shape's code once, when it is first used (both cached).  Compiling every kernel into
every routine made each routine's first compile twice as long; compiling a routine per
kernel made a study of several kernels pay for every routine once per kernel.

The kernel code of a shape holds its two evaluations, chosen by an operation code:

* ``pair_table(index, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)`` (the line
  engine): for a block of sorted 1D particles, the scaled offset and the two shape values
  of every unordered pair ``(b, b + k)`` in one vectorisable loop per offset ``k``; the
  gradient methods read it instead of evaluating the kernel once per ordered pair (half
  the evaluations, and a loop that SIMD can run);
* ``shape_eval(index, q, n, W, D, with_w)`` (the cells engine): ``D[t] = dw(q[t])`` and,
  if ``with_w``, ``W[t] = w(q[t])`` for ``t < n``.

Both are callable from jitted code (through the index's address, or directly for a
literal index) and from Python (and under NUMBA_DISABLE_JIT).  An index outside
``SHAPES`` raises ValueError (in jitted code too), never a silent default.
"""
from __future__ import annotations

import operator

from numba import int64, literally, types, uint64
from numba.extending import overload

from sphconv._jit import JIT_OPTIONS, NativeFunction, call_native, jit
from sphconv.kernels.shapes import shape_of

__all__ = ["KernelIndex", "pair_table", "shape_eval", "kernel_code"]

_UNKNOWN = "unknown kernel index: not a position of sphconv.kernels.shapes.SHAPES"

#: Operation codes of ``kernel_code``.
_OP_TABLE = 0
_OP_EVAL = 1


class KernelIndex:
    """A kernel's shape index as jitted code receives it (``Kernel.index``).

    In Python it is the int (``int(k)``, ``operator.index(k)``, ``k == 0``, hashing,
    pickling).  Numba types every ``KernelIndex`` alike (``_numba_type_``) and passes it
    as ``address``: the machine address of ``kernel_code`` compiled for this shape alone.
    The first routine call with an index not ``loaded`` spends about half a second
    compiling its code, or a hundredth of a second loading it from the cache.
    """

    __slots__ = ("_value", "_address")

    def __init__(self, value: int):
        self._value = operator.index(value)
        self._address = 0

    @property
    def address(self) -> int:
        """Where the kernel code of this index starts (compiled, or loaded from Numba's
        cache, on first use: reading it is how to do that ahead of a call)."""
        if not self._address:
            self._address = _code_address(self._value)
        return self._address

    @property
    def loaded(self) -> bool:
        """Whether the kernel code of this index is compiled or loaded in this process."""
        return bool(self._address)

    def __index__(self) -> int:
        return self._value

    __int__ = __index__

    def __eq__(self, other) -> bool:
        try:
            return self._value == operator.index(other)
        except TypeError:
            return NotImplemented

    def __hash__(self) -> int:
        return hash(self._value)

    def __repr__(self) -> str:
        return f"KernelIndex({self._value})"

    def __reduce__(self):
        return (KernelIndex, (self._value,))


@jit(inline=True)
def _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, with_w):
    """Rows k = 0..kmax of the pair table for the bases b in [c0, c1) (see pair_table)."""
    n = uint64(x.size)
    ncol = uint64(c1 - c0)
    first = uint64(c0)
    # row k = 0 (each particle with itself): s = (x_b - x_b) / h = +0 for finite x,
    # the same values for every b
    s0 = (x[first] - x[first]) / h
    w0 = w(abs(s0) * qscale) if with_w else 0.0
    dw0 = dw(abs(s0) * qscale)
    for b in range(ncol):
        S[b] = s0
        Dt[b] = dw0
        if with_w:
            Wt[b] = w0
    for k in range(uint64(1), uint64(kmax) + uint64(1)):
        row = k * ncol
        stop = min(uint64(c1), n - k) if k < n else first
        for b in range(first, stop):
            s = (x[b] - x[b + k]) / h
            q = abs(s) * qscale
            # values first, then the stores: a store between the two evaluations makes
            # LLVM split it into masked stores per branch of w, which are slow
            wv = w(q) if with_w else 0.0
            dv = dw(q)
            S[row + (b - first)] = s
            Dt[row + (b - first)] = dv
            if with_w:
                Wt[row + (b - first)] = wv


@jit(inline=True)
def _eval_rows(q, n, W, D, w, dw, with_w):
    """``D[t] = dw(q[t])`` (and ``W[t] = w(q[t])`` if ``with_w``) for t < n."""
    for t in range(uint64(n)):  # unsigned: no wraparound code, so it can vectorise
        qt = q[t]
        wv = w(qt) if with_w else 0.0
        dv = dw(qt)
        D[t] = dv
        if with_w:
            W[t] = wv


def _shape_w(k):
    """The ``w`` of kernel index ``k``; jitted, for a literal ``k``."""
    return shape_of(k)[0]


def _shape_dw(k):
    """The ``dw`` of kernel index ``k``; jitted, for a literal ``k``."""
    return shape_of(k)[1]


def _shape_jit(which):
    """The overload of ``_shape_w`` (``which`` 0) or ``_shape_dw`` (1): for a literal
    index, that shape's function itself, as a value."""
    def typer(k):
        if isinstance(k, types.IntegerLiteral) and shape_of(k.literal_value) is not None:
            fn = shape_of(k.literal_value)[which]
            return lambda k: fn
    return typer


overload(_shape_w, prefer_literal=True)(_shape_jit(0))
overload(_shape_dw, prefer_literal=True)(_shape_jit(1))


@jit(wrappers=False)
def kernel_code(k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """The kernel code of one shape (``k`` a literal): what a ``KernelIndex`` points at.

    ``op == _OP_TABLE``: the pair table (``pair_table``'s arguments).  ``op == _OP_EVAL``:
    the batched evaluation, with ``q = x``, ``n = c1``, ``W = Wt``, ``D = Dt`` (``h``,
    ``qscale``, ``c0``, ``kmax`` and ``S`` unread).  Both ``with_w`` variants are in it.
    """
    w = _shape_w(k)
    dw = _shape_dw(k)
    if op == _OP_TABLE:
        if with_w:
            _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, True)
        else:
            _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, False)
    else:
        if with_w:
            _eval_rows(x, c1, Wt, Dt, w, dw, True)
        else:
            _eval_rows(x, c1, Wt, Dt, w, dw, False)


# The argument types of kernel_code after k (a literal, passed as an int64 and not
# read): Numba's type of every KernelIndex is the address of a function of these.
_ARRAY = types.Array(types.float64, 1, "C")
_CODE_ARGS = (types.int64, _ARRAY, types.float64, types.float64, types.int64, types.int64,
              types.int64, _ARRAY, _ARRAY, _ARRAY, types.boolean)
KernelIndex._numba_type_ = NativeFunction((types.int64, *_CODE_ARGS))


def _code_address(k: int) -> int:
    """Address of the native code of ``kernel_code`` for index ``k`` (a literal),
    compiled on first use or loaded from the cache; ValueError outside ``SHAPES``."""
    if shape_of(k) is None:
        raise ValueError(_UNKNOWN)
    sig = (types.IntegerLiteral(k), *_CODE_ARGS)
    if sig not in kernel_code.overloads:
        kernel_code.compile(sig)
    cres = kernel_code.overloads[sig]
    return cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)


def _code(k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """``kernel_code`` for any index: this body runs in Python (and under
    NUMBA_DISABLE_JIT); jitted code gets ``_code_jit``.  ValueError outside ``SHAPES``."""
    shapes = shape_of(k)
    if shapes is None:
        raise ValueError(_UNKNOWN)
    w, dw = shapes
    if op == _OP_TABLE:
        _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, with_w)
    else:
        _eval_rows(x, c1, Wt, Dt, w, dw, with_w)


@overload(_code, prefer_literal=True, jit_options=JIT_OPTIONS)
def _code_jit(k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """Jitted ``_code``, chosen while typing.

    * a ``KernelIndex``: the shape's own compiled code, through its address
      (``call_native``), so the caller holds no kernel's code;
    * a literal index: ``kernel_code`` for it, called directly; an index outside
      ``SHAPES`` raises ValueError when run, as the Python body does;
    * a plain int: retried as a literal (``literally``).  That works, but Numba re-types
      such a call every time, so pass ``Kernel.index``.
    """
    if isinstance(k, NativeFunction):
        def by_address(k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
            call_native(k, 0, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)
        return by_address
    if not isinstance(k, types.IntegerLiteral):
        return lambda k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w: literally(k)
    if shape_of(k.literal_value) is None:
        def unknown(k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
            raise ValueError(_UNKNOWN)
        return unknown

    def direct(k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
        kernel_code(k, op, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)
    return direct


@jit
def pair_table(index, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """Shape values of the unordered pairs (b, b + k), b in [c0, c1), 0 <= k <= kmax.

    With ``ncol = c1 - c0`` and ``e = k * ncol + (b - c0)`` it writes
    ``S[e] = (x[b] - x[b + k]) / h``, ``Dt[e] = dw(|S[e]| qscale)`` and, if
    ``with_w``, ``Wt[e] = w(|S[e]| qscale)`` for every ``b + k < x.size``: exactly the
    numbers the per-pair formula gives, since ``x_i - x_j = -(x_j - x_i)`` in floating
    point (x finite, as validated by the API).  ``index`` is ``Kernel.index``: the kernel
    is chosen when the call is compiled (``_code``), not in the loops.  ValueError for an
    index outside the table of shapes.
    """
    _code(index, _OP_TABLE, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)


@jit
def shape_eval(index, q, n, W, D, with_w):
    """``D[t] = dw(q[t])`` and, if ``with_w``, ``W[t] = w(q[t])`` for ``t < n``, for the
    shape ``index`` (``Kernel.index``); ValueError for an index outside the table."""
    _code(index, _OP_EVAL, q, 0.0, 0.0, int64(0), int64(n), int64(0), q, W, D, with_w)
