"""The one place that sets Numba's options for every jitted function of sphconv.

* ``cache=True``: compiled code is written to Numba's cache (``NUMBA_CACHE_DIR``, else
  ``__pycache__`` beside the source, else Numba's user-wide cache; when none is writable,
  a private directory under the temporary directory, else no cache, with one message on
  stderr: ``_decorate``) and loaded by later processes;
* ``error_model="numpy"``: a division by zero gives inf or NaN as in NumPy instead of
  raising (the routines detect and flag those particles themselves), and the division
  needs no zero check, so loops vectorise;
* ``fastmath=False``: IEEE arithmetic, no reassociation or FMA contraction, so results
  are the same at every thread count and on every x86-64 CPU.  Never turn it on: the
  bit-identity tests and the committed results depend on it.

``inline=True`` marks small helpers that are inlined at Numba's IR level into their
callers (``inline="always"``): needed where a helper takes another jitted function as an
argument (the accumulator of a sweep), so the caller can still be cached.
``wrappers=False`` compiles no Python entry point, for a function only jitted code calls
(through its address: ``sphconv.kernels.index.kernel_code``).

The rest of this module is how jitted code calls a function through its machine
address (``address_of``, ``call_native``, and ``native_call`` for intrinsics): what
keeps a cold compile short (see the comment below).  ``OPTIONS`` and ``JIT_OPTIONS``
also apply to the implementations of ``numba.extending.overload``.
"""
from __future__ import annotations

from collections.abc import Callable

import os
import stat
import sys
import tempfile

from llvmlite import ir as llvm_ir
from numba import config, njit, types
from numba.core import cgutils
from numba.extending import NativeValue, intrinsic, models, register_model, unbox

__all__ = ["jit", "numba_svml", "OPTIONS", "JIT_OPTIONS", "NativeFunction", "native_call", "address_of",
           "call_native"]

OPTIONS = {"cache": True, "error_model": "numpy", "fastmath": False}
#: The options without ``cache``: for ``numba.extending.overload(jit_options=...)``,
#: whose implementations are compiled into (and cached with) their callers.
JIT_OPTIONS = {k: v for k, v in OPTIONS.items() if k != "cache"}


def jit(fn: Callable | None = None, *, parallel: bool = False, inline: bool = False,
        wrappers: bool = True, cache: bool = True) -> Callable:
    """Decorator: ``@jit``, ``@jit(parallel=True)``, ``@jit(inline=True)`` or
    ``@jit(wrappers=False)`` (no Python or C entry point is compiled: for a function
    that only jitted code calls, directly or through its address; Python cannot call
    it).  ``cache=False``: compile in every process, never from Numba's on-disk cache
    (whose index checks only the decorated function's own file, not the jitted
    functions it calls in other files)."""
    opts = dict(OPTIONS)
    if not cache:
        opts.pop("cache", None)
    if parallel:
        opts["parallel"] = True
    if inline:
        opts["inline"] = "always"
    if not wrappers:
        opts["no_cpython_wrapper"] = True
        opts["no_cfunc_wrapper"] = True

    def deco(f):
        return _decorate(f, opts)

    return deco(fn) if fn is not None else deco


# ------------------------------------------------- an unwritable cache directory
#
# With ``cache=True`` Numba picks a cache directory when a function is decorated (at the
# import of sphconv): NUMBA_CACHE_DIR if set and writable, else ``__pycache__`` beside the
# source, else the user-wide cache (~/.cache/numba or $XDG_CACHE_HOME/numba); when none
# of them is writable (a read-only site-packages and home) it raises RuntimeError "cannot
# cache function ...: no locator available".  ``_decorate`` catches exactly that error,
# points ``numba.config.CACHE_DIR`` at a private directory under the temporary directory
# and decorates again; if that is not usable either, it compiles without a cache.  One
# message on stderr per process says which, and how to choose with NUMBA_CACHE_DIR.

_NO_LOCATOR = "no locator available"
#: What the fallback did, once per process: None (not needed yet), a directory, or "".
_fallback_state: list = [None]


def numba_svml() -> bool:
    """Whether Numba vectorises math functions with Intel SVML (not the C library): the
    test functions then call libm from the interpreter (``sphconv.fields.ops``), and the
    manifest records it (``sphconv.results.machine``)."""
    return bool(getattr(config, "USING_SVML", False))


def _decorate(f, opts):
    """``njit(**opts)(f)``; when ``opts`` asks for a cache and Numba finds no writable
    cache directory, the same with the fallback cache directory, else without a cache.
    Any other error is raised unchanged."""
    try:
        return njit(**opts)(f)
    except RuntimeError as exc:
        if not opts.get("cache") or _NO_LOCATOR not in str(exc):
            raise
    if _fallback_state[0] is None:
        _fallback_state[0] = _use_fallback_dir()
    if _fallback_state[0]:
        try:
            return njit(**opts)(f)
        except RuntimeError as exc:
            if _NO_LOCATOR not in str(exc):
                raise
    return njit(**dict(opts, cache=False))(f)


def _private_dir(path: str) -> bool:
    """Make ``path`` (mode 0700) if missing; True when it is then a directory owned by
    this user, writable by nobody else, where a file can be created.  A directory in a
    shared /tmp that someone else made is refused: code loaded from it would run here."""
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        st = os.lstat(path)
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
            return False
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return False
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _use_fallback_dir() -> str:
    """Point ``numba.config.CACHE_DIR`` at ``<tempdir>/sphconv-numba-cache-<uid>`` when
    that is a private writable directory and return it, else return "" (compile without
    a cache); print one message to stderr saying which."""
    given = os.environ.get("NUMBA_CACHE_DIR", "")
    where = (f"NUMBA_CACHE_DIR={given} is not writable" if given else
             "neither sphconv's __pycache__ nor Numba's user cache directory is writable")
    path = os.path.join(tempfile.gettempdir(), f"sphconv-numba-cache-{os.getuid()}")
    if _private_dir(path):
        config.CACHE_DIR = path
        what = f"compiled code is cached in {path} instead"
    else:
        path = ""
        what = "compiled code is not cached: every process compiles again"
    print(f"sphconv: {where}; {what}.  To choose the cache directory, set "
          f"NUMBA_CACHE_DIR to a writable one (export NUMBA_CACHE_DIR=/path/to/dir).",
          file=sys.stderr)
    return path


# ------------------------------------------------- calls through a machine address
#
# Numba compiles a jitted callee into every caller: the callee's code is linked into the
# caller's module, then optimised and turned into machine code again there, at every
# level of the call chain.  A parallel routine has four such levels of its own (the
# parfor body, two wrappers, the routine), so code it calls directly is compiled five
# times.  ``address_of`` links a function into the one caller that takes its address
# (cached code needs the link) and returns a ``NativeFunction`` value; ``call_native``
# calls that value from anywhere, a ``prange`` body included, without linking it again:
# two compiled copies instead of five.  The call is an ordinary native call (Numba's
# calling convention, exceptions propagated); only LLVM can no longer inline it.


class NativeFunction(types.Type):
    """The native entry of a jitted function compiled for ``argtypes`` (returning
    nothing), as a machine address: made by ``address_of`` in jitted code, or passed
    from Python by an object with this ``_numba_type_`` and an ``address`` attribute."""

    def __init__(self, argtypes):
        self.argtypes = tuple(argtypes)
        super().__init__(name=f"NativeFunction{self.argtypes}")


@register_model(NativeFunction)
class _AddressModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, llvm_ir.IntType(64))


@unbox(NativeFunction)
def _unbox_address(typ, obj, c):
    """A Python object whose ``_numba_type_`` is a ``NativeFunction`` (``sphconv.kernels.
    KernelIndex``) passes its ``address`` attribute; an exception there is raised."""
    value = cgutils.alloca_once_value(c.builder, c.context.get_constant(types.int64, 0))
    addr = c.pyapi.object_getattr_string(obj, "address")
    with c.builder.if_then(cgutils.is_not_null(c.builder, addr), likely=True):
        c.builder.store(c.pyapi.long_as_longlong(addr), value)
        c.pyapi.decref(addr)
    return NativeValue(c.builder.load(value), is_error=c.pyapi.c_api_error())


def native_call(context, builder, address, argtypes, fromtypes, values):
    """Lowering helper: call the function at ``address`` (an LLVM i64), compiled by Numba
    for ``argtypes`` and returning nothing, with ``values`` of ``fromtypes`` (cast to
    ``argtypes``); an exception it raises is propagated."""
    values = [context.cast(builder, v, t, to) for v, t, to in zip(values, fromtypes, argtypes)]
    fnty = context.call_conv.get_function_type(types.none, argtypes)
    fn = builder.inttoptr(address, fnty.as_pointer())
    status, _ = context.call_conv.call_function(builder, fn, types.none, argtypes, values)
    with cgutils.if_unlikely(builder, status.is_error):
        context.call_conv.return_status_propagate(builder, status)


def _address_of_py(fn, *args):
    return fn


def _call_native_py(fn, *args):
    fn(*args)


@intrinsic
def _address_of(typingctx, fn, *args):
    argtypes = tuple(args)
    fn.dispatcher.compile(argtypes)
    cres = fn.dispatcher.overloads[argtypes]

    def codegen(context, builder, signature, llargs):
        context.add_linking_libs([cres.library])
        fnty = context.call_conv.get_function_type(types.none, argtypes)
        entry = cgutils.get_or_insert_function(builder.module, fnty, cres.fndesc.llvm_func_name)
        return builder.ptrtoint(entry, llvm_ir.IntType(64))

    return NativeFunction(argtypes)(fn, types.StarArgTuple.from_types(args)), codegen


@intrinsic
def _call_native(typingctx, fn, *args):
    # the arguments arrive packed by the call, not as a tuple variable, which would
    # hold (count) a reference to each array in every iteration of a prange loop
    def codegen(context, builder, signature, llargs):
        values = cgutils.unpack_tuple(builder, llargs[1], len(args))
        native_call(context, builder, llargs[0], fn.argtypes, args, values)
        return context.get_dummy_value()

    return types.none(fn, types.StarArgTuple.from_types(args)), codegen


#: ``address_of(fn, *args)``: ``fn`` (a jitted function returning nothing) compiled for
#: the types of ``args``, as a ``NativeFunction``; ``call_native(at, *args)`` calls it
#: (arguments cast to the types given to ``address_of``).  Under NUMBA_DISABLE_JIT they
#: are ``fn`` itself and ``fn(*args)``.
address_of = _address_of_py if config.DISABLE_JIT else _address_of
call_native = _call_native_py if config.DISABLE_JIT else _call_native
