"""The kernels in d = 1, 2, 3 dimensions: normalisations, the Wendland d >= 2 shapes, and
the batched shape evaluation the cells engine calls.

Contract
--------
``W(r, h) = sigma_d / h^d * w(|r| / h)`` with support ``kappa h`` (../shared/paper/
NOTES-nd.md).  ``for_dim(kernel, d)`` returns the ``Kernel`` of dimension d: the same
name and kappa, ``sigma`` the d-dimensional normalisation (so that it integrates to one
over the d-ball), ``dim = d``, and for the Wendland kernels at d >= 2 their d >= 2
functions ``(1 - q/2)^4 (2q + 1)`` (C2), ``(1 - q/2)^6 (35/12 q^2 + 3q + 1)`` (C4),
``(1 - q/2)^8 (4q^3 + 25/4 q^2 + 4q + 1)`` (C6).  ``for_dim(kernel, 1)`` is the 1D
kernel itself, unchanged.  The Gaussian ``exp(-q^2) - exp(-9)`` cut at q = 3 is
renormalised for its cut in each dimension:

* d = 2: ``2 pi int_0^3 (e^-q^2 - e^-9) q dq = pi (1 - 10 e^-9)``;
* d = 3: ``4 pi int_0^3 (e^-q^2 - e^-9) q^2 dq = pi^1.5 erf(3) - 42 pi e^-9``.

Overriding kappa stretches the shape, ``W(r, h; kappa') = sigma s^d / h^d w(s |r| / h)``
with ``s = kappa / kappa'`` (so it still integrates to one in d dimensions):
``Kernel.scaled_nd`` gives ``(qscale, norm) = (s, sigma s^d)``.

Jitted code reaches the shape of a d-dimensional kernel through ``Kernel.sid``, a
``ShapeIndex``: to Numba one type for every kernel, passed as the address of the
batched evaluation ``_shape_eval`` compiled for that shape alone (the pattern of
``kernels.KernelIndex``): the cells engine is compiled once for all kernels.
``_shape_eval(sid, q, n, W, D, with_w)`` writes ``D[t] = dw(q[t])`` and, if ``with_w``,
``W[t] = w(q[t])`` for ``t < n``.

To add a kernel, add it to kernels.py and its normalisations to ``_SIGMA`` here (and, if
its shape changes with d, the shape functions to ``_ND_SHAPES``).
"""
from __future__ import annotations

import math
import operator
from dataclasses import replace

from numba import literally, types, uint64
from numba.extending import overload

from sphconv._jit import JIT_OPTIONS, NativeFunction, call_native, jit
from sphconv.values import is_whole

__all__ = ["DIMS", "for_dim", "AddressIndex", "literal_address", "ShapeIndex", "shape_eval",
           "sigma_table"]

#: The spatial dimensions the kernels are defined in.
DIMS = (1, 2, 3)

_PI = math.pi
_TAIL = math.exp(-9.0)
#: sigma_d per kernel and dimension (NOTES-nd.md); None: not defined in that dimension.
_SIGMA = {
    "cubic_spline": (2.0 / 3.0, 10.0 / (7.0 * _PI), 1.0 / _PI),
    "quintic_spline": (1.0 / 120.0, 7.0 / (478.0 * _PI), 1.0 / (120.0 * _PI)),
    "wendland_c2": (None, 7.0 / (4.0 * _PI), 21.0 / (16.0 * _PI)),
    "wendland_c4": (None, 9.0 / (4.0 * _PI), 495.0 / (256.0 * _PI)),
    "wendland_c6": (None, 39.0 / (14.0 * _PI), 1365.0 / (512.0 * _PI)),
    "gaussian": (None, 1.0 / (_PI * (1.0 - 10.0 * _TAIL)),
                 1.0 / (_PI ** 1.5 * math.erf(3.0) - 42.0 * _PI * _TAIL)),
}


# ----------------------------------------------- Wendland functions for d >= 2, q < 2
@jit
def _wc2_w(q):
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    return t2 * t2 * (2.0 * q + 1.0)


@jit
def _wc2_dw(q):
    # d/dq (1 - q/2)^4 (2q + 1) = -5 q (1 - q/2)^3
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    return -5.0 * q * t * t * t


@jit
def _wc4_w(q):
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    return t2 * t2 * t2 * (35.0 / 12.0 * q * q + 3.0 * q + 1.0)


@jit
def _wc4_dw(q):
    # d/dq (1 - q/2)^6 (35/12 q^2 + 3q + 1) = -(14/3) q (1 + 5q/2) (1 - q/2)^5
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    return -14.0 / 3.0 * q * (1.0 + 2.5 * q) * t2 * t2 * t


@jit
def _wc6_w(q):
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    t4 = t2 * t2
    return t4 * t4 * (((4.0 * q + 6.25) * q + 4.0) * q + 1.0)


@jit
def _wc6_dw(q):
    # d/dq (1 - q/2)^8 (4q^3 + 25/4 q^2 + 4q + 1) = -(11/2) q (1 + 7q/2 + 4q^2) (1 - q/2)^7
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    t4 = t2 * t2
    return -5.5 * q * ((4.0 * q + 3.5) * q + 1.0) * t4 * t2 * t


#: Shape functions of the kernels whose shape in d >= 2 differs from 1D.
_ND_SHAPES = {"wendland_c2": (_wc2_w, _wc2_dw), "wendland_c4": (_wc4_w, _wc4_dw),
              "wendland_c6": (_wc6_w, _wc6_dw)}


def _shape_list():
    """Every shape jitted code can reach, by position: the 1D kernels in registry order,
    then the d >= 2 shapes of ``_ND_SHAPES``."""
    from sphconv.kernels.shapes import _KERNEL_LIST

    return tuple((k.w, k.dw) for k in _KERNEL_LIST) + tuple(_ND_SHAPES.values())


_SHAPES = None


def _shapes(k: int):
    """``(w, dw)`` of shape index ``k``, or None outside the list."""
    global _SHAPES
    if _SHAPES is None:
        _SHAPES = _shape_list()
    k = operator.index(k)
    return _SHAPES[k] if 0 <= k < len(_SHAPES) else None


class AddressIndex:
    """A registry index that jitted code receives as a machine address: an int to Python
    (``int(k)``, ``operator.index(k)``, ``k == 0``, hashing, pickling); a subclass sets
    ``_numba_type_`` (a ``NativeFunction``) and defines ``_compile_address``, which
    returns the address of the native code compiled for this index alone."""

    __slots__ = ("_value", "_address")

    def __init__(self, value: int):
        self._value = operator.index(value)
        self._address = 0

    @property
    def address(self) -> int:
        """Where the code compiled for this index starts (compiled, or loaded from Numba's
        cache, on first use: reading it is how to do that ahead of a call)."""
        if not self._address:
            self._address = self._compile_address()
        return self._address

    @property
    def loaded(self) -> bool:
        """Whether the code of this index is compiled or loaded in this process."""
        return bool(self._address)

    def _compile_address(self) -> int:
        raise NotImplementedError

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
        return f"{type(self).__name__}({self._value})"

    def __reduce__(self):
        return (type(self), (self._value,))


def literal_address(dispatcher, value: int, argtypes: tuple) -> int:
    """Address of ``dispatcher`` compiled for ``(IntegerLiteral(value), *argtypes)``
    (compiled on first use, or loaded from the cache)."""
    sig = (types.IntegerLiteral(value), *argtypes)
    if sig not in dispatcher.overloads:
        dispatcher.compile(sig)
    cres = dispatcher.overloads[sig]
    return cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)


class ShapeIndex(AddressIndex):
    """A shape's index as jitted code receives it (``Kernel.sid``): to Numba the address
    of ``_shape_eval`` compiled for this shape alone."""

    __slots__ = ()

    def _compile_address(self) -> int:
        return literal_address(_shape_eval, self._value, _EVAL_ARGS)


@jit(inline=True)
def _eval_rows(q, n, W, D, w, dw, with_w):
    for t in range(uint64(n)):  # unsigned: no wraparound code, so it can vectorise
        qt = q[t]
        wv = w(qt) if with_w else 0.0
        dv = dw(qt)
        D[t] = dv
        if with_w:
            W[t] = wv


def _shape_w(k):
    return _shapes(k)[0]


def _shape_dw(k):
    return _shapes(k)[1]


def _shape_jit(which):
    def typer(k):
        if isinstance(k, types.IntegerLiteral) and _shapes(k.literal_value) is not None:
            fn = _shapes(k.literal_value)[which]
            return lambda k: fn
    return typer


overload(_shape_w, prefer_literal=True)(_shape_jit(0))
overload(_shape_dw, prefer_literal=True)(_shape_jit(1))


@jit(wrappers=False)
def _shape_eval(sid, q, n, W, D, with_w):
    """The batched evaluation compiled for one shape (``sid`` a literal)."""
    w = _shape_w(sid)
    dw = _shape_dw(sid)
    if with_w:
        _eval_rows(q, n, W, D, w, dw, True)
    else:
        _eval_rows(q, n, W, D, w, dw, False)


_ARRAY = types.Array(types.float64, 1, "C")
_EVAL_ARGS = (_ARRAY, types.int64, _ARRAY, _ARRAY, types.boolean)
ShapeIndex._numba_type_ = NativeFunction((types.int64, *_EVAL_ARGS))


def _eval_py(sid, q, n, W, D, with_w):
    """Python body (NUMBA_DISABLE_JIT); jitted code gets the overload below."""
    shapes = _shapes(sid)
    if shapes is None:
        raise ValueError("unknown shape index")
    _eval_rows(q, n, W, D, shapes[0], shapes[1], with_w)


def shape_eval(sid, q, n, W, D, with_w):
    """``D[t] = dw(q[t])`` and, if ``with_w``, ``W[t] = w(q[t])`` for ``t < n``, for the
    shape ``sid`` (a ``ShapeIndex``): callable from jitted code (through the shape's
    address) and from Python."""
    _eval_py(sid, q, n, W, D, with_w)


@overload(shape_eval, jit_options=JIT_OPTIONS)
def _shape_eval_jit(sid, q, n, W, D, with_w):
    if isinstance(sid, NativeFunction):
        def by_address(sid, q, n, W, D, with_w):
            call_native(sid, 0, q, n, W, D, with_w)
        return by_address
    if not isinstance(sid, types.IntegerLiteral):
        return lambda sid, q, n, W, D, with_w: literally(sid)

    def direct(sid, q, n, W, D, with_w):
        _shape_eval(sid, q, n, W, D, with_w)
    return direct


def sigma_table() -> dict:
    """``{kernel name: (sigma_1, sigma_2, sigma_3)}`` (None where not defined: the
    Wendland and Gaussian 1D values live in kernels.py)."""
    return dict(_SIGMA)


def for_dim(kernel, d: int):
    """The ``Kernel`` of dimension ``d`` (module docstring); ValueError for a dimension
    outside 1..3 or a kernel without a normalisation there."""
    if not is_whole(d) or d not in DIMS:
        raise ValueError(f"dimension must be one of {', '.join(map(str, DIMS))}; got {d!r}")
    d = int(d)
    if d == 1:
        return kernel
    sig = _SIGMA.get(kernel.name, (None,) * 3)[d - 1]
    if sig is None:
        raise ValueError(f"kernel {kernel.name!r} has no normalisation in {d}D")
    if kernel.name in _ND_SHAPES:
        w, dw = _ND_SHAPES[kernel.name]
        from sphconv.kernels.shapes import _KERNEL_LIST  # the d >= 2 shapes follow the 1D ones (_shape_list)

        sid = len(_KERNEL_LIST) + list(_ND_SHAPES).index(kernel.name)
        note = f"{kernel.name.replace('_', ' ').title()}, d >= 2 form"
    else:
        w, dw, sid, note = kernel.w, kernel.dw, int(kernel.kid), kernel.note
    return replace(kernel, w=w, dw=dw, sigma=sig, note=note, dim=d, sid=ShapeIndex(sid))
