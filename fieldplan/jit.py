"""Compiled kernels cached on disk, keyed by every source they compile in.

numba finds a cached kernel by the kernel's own bytecode and its own file's stamp; a change to
a function of another module that the kernel calls or inlines (a formula of
:mod:`fieldplan.controller.equations`, a layout, an angle wrap, a footprint query) would not be
seen, and a stale kernel would be loaded. :func:`key_by_sources` adds a digest of those
modules' files to the cache key of every cached kernel of a module; each module with cached
kernels calls it once, at its end, naming what its kernels compile in.

The decorators every kernel module compiles with are here too: cached on disk, IEEE arithmetic
as numpy's (inf and nan, no ZeroDivisionError) and only it (no contraction into fused
multiply-adds, which would round differently where a helper is inlined into a caller compiled
with it than where it is called from the cache).
"""

from __future__ import annotations

import functools
import hashlib
import pathlib

import numpy as np
from numba import njit

from fieldplan.errors import FieldplanError

#: numba options of a kernel compiled without numba's runtime (its reference counts): the
#: kernel takes arrays, writes into them and returns numbers or tuples, and numba refuses to
#: compile one that allocates an array or returns a view. With the runtime, each array a
#: compiled function takes or views is counted in and out by atomic instructions, at each call
#: of a helper that is not inlined: 0.6-0.8 of a closed-loop step's time on a 2-core machine
#: (measured with perf), and 80 ns an array argument of a call from Python.
NO_RUNTIME = {"_nrt": False}

#: A kernel without numba's reference counts (:data:`NO_RUNTIME`): it writes into the arrays it
#: is given.
kernel = njit(cache=True, error_model="numpy", **NO_RUNTIME)
#: A kernel that allocates arrays (or calls one that does), with numba's reference counts.
kernel_alloc = njit(cache=True, error_model="numpy")
#: A helper inlined into its callers (one compiled function, no call between them).
kernel_inline = njit(cache=True, error_model="numpy", inline="always")


def bound_kernel(dispatcher, bound, example):
    """A kernel with its first arguments ``bound``, compiled for them and for free arguments of
    the types of ``example`` (loaded from the cache or compiled once), called without numba's
    dispatch.

    numba's dispatcher finds the compiled version by the types of every argument of every
    call: about 0.6 us of the 1.2 us a footprint query of a dozen arguments costs from Python.
    A sampling planner's validity callback is called some 200,000 times a plan with the field's
    arrays and a pose: bound here once, the version found computes the same without the search.
    The free arguments are numbers or tuples of numbers (what can be checked at each call):
    numbers are converted as numba converts them (an int for a float, a float for an int
    rounded toward zero), a tuple of another size or anything else raises TypeError or
    ValueError; arrays are bound, never free (a compiled version takes an array of another
    kind without a check).

    Parameters
    ----------
    dispatcher : numba dispatcher
        A kernel (:data:`kernel`, :data:`kernel_alloc`).
    bound : tuple
        Its first arguments, arrays among them.
    example : tuple
        Free arguments of the types it will be called with: numbers, or tuples of numbers.

    Returns
    -------
    functools.partial
        ``f(*free)``: ``dispatcher(*bound, *free)``.

    Raises
    ------
    FieldplanError
        When an example is not a number or a tuple of numbers.

    Examples
    --------
    >>> import numpy as np
    >>> @njit
    ... def scaled(a, k, pair):
    ...     return a.sum() * k + pair[0] - pair[1]
    >>> f = bound_kernel(scaled, (np.arange(3.0),), (1.0, (0.0, 0.0)))
    >>> f(2.0, (1.0, 0.5)), f(2, (0, 1))
    (6.5, 5.0)
    """
    for a in example:
        if not (_number(a) or (isinstance(a, tuple) and all(_number(v) for v in a))):
            raise FieldplanError(f"bound_kernel: a free argument must be a number or a tuple of "
                                 f"numbers, got {type(a).__name__}")
    types = tuple(dispatcher.typeof_pyval(a) for a in (*bound, *example))
    dispatcher.compile(types)
    return functools.partial(dispatcher.get_overload(types), *bound)


def _number(a) -> bool:
    return isinstance(a, (int, float, np.integer, np.floating))


def sources_digest(modules) -> str:
    """SHA-256 of the source files of ``modules``, in order.

    Parameters
    ----------
    modules : iterable of module
        Python modules with a ``__file__``.

    Returns
    -------
    str
        The hex digest.
    """
    digest = hashlib.sha256()
    for module in modules:
        digest.update(pathlib.Path(module.__file__).read_bytes())
    return digest.hexdigest()


def key_by_sources(namespace: dict, modules) -> int:
    """Key every cached kernel in ``namespace`` (a module's globals) also by the sources of
    ``modules``.

    Parameters
    ----------
    namespace : dict
        The module's ``globals()``: its numba dispatchers with ``cache=True`` are keyed.
    modules : iterable of module
        The modules whose functions its kernels compile in (their own module need not be
        named: numba keys a kernel by its own file).

    Returns
    -------
    int
        How many kernels were keyed.
    """
    stamp = sources_digest(modules)
    keyed = 0
    for obj in list(namespace.values()):
        cache = getattr(obj, "_cache", None)
        key = getattr(cache, "_index_key", None)
        if key is not None and not getattr(key, "_fieldplan_keyed", False):
            def keyed_index(sig, codegen, _key=key):
                return _key(sig, codegen) + (stamp,)
            keyed_index._fieldplan_keyed = True
            cache._index_key = keyed_index
            keyed += 1
    return keyed
