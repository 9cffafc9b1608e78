"""The batch API: distances of many pairs per call, on NumPy arrays.

Six functions give SSV distances [m] (``sphere_sphere_batch`` ...
``rectangle_rectangle_batch``, one per pair type) and five give squared core
distances [m^2] (``point_segment_sqdist`` ... ``rectangle_rectangle_sqdist``).
All eleven are made by one factory from the table at the end of this module:
each row names the function, its arguments (a shape group of fields per
core) and the kernel of :mod:`planner.ssv.pairs` it evaluates.

Evaluation: the arguments broadcast against each other. An argument without
leading dimensions (one obstacle against many link capsules, the planner's
hot path) is passed to the kernel as Python floats, which is about twice as
fast as materialising it; the others are split into contiguous components and
evaluated in chunks of 8192 pairs that keep the temporaries in cache, without
a Python loop per pair. The kernels are the ones the scalar API runs on
floats, with the same IEEE operations in the same order, so batch and scalar
results are bit for bit identical. Inputs are not validated beyond their
shapes (NaN in, NaN out; rotations must be orthonormal); the shape classes
validate.

Compiled kernels: where numba can be imported (a dependency of ssvplan), each
call runs the same kernel compiled (:mod:`planner.ssv.compiled`, bit for bit
the same results, 2-4.5x faster per pair), and the arms' capsules are placed
and measured in compiled loops too (:class:`planner.ssv.compiled.ChainCapsules`);
see :func:`kernel_backend`. Importing numba and its first call cost about
0.5 s per process, which a planning run earns back (Example 1 end to end:
5.8 s against 8.3 s with NumPy). ``SSVPLAN_KERNELS=numpy`` runs the NumPy
evaluation above, the reference the tests compare the compiled one with.
"""

from __future__ import annotations

import inspect
import math
import os
import warnings
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from planner.errors import GeometryError, PlannerError
from planner.ssv.ops import ARRAY_OPS
from planner.ssv.pairs import (
    PAIRS,
    sqdist_point_rect,
    sqdist_point_segment,
    sqdist_rect_rect,
    sqdist_segment_rect,
    sqdist_segment_segment,
)
from planner.ssv.validation import FloatArray
from robots.errors import RobotError
from robots.parallel import THREADS_ENV, env_values, thread_count

__all__ = [
    "KERNELS_ENV",
    "SSV_BATCH",
    "capsule_capsule_batch",
    "capsule_rectangle_batch",
    "capsule_sphere_batch",
    "kernel_backend",
    "point_rectangle_sqdist",
    "point_segment_sqdist",
    "rectangle_rectangle_batch",
    "rectangle_rectangle_sqdist",
    "segment_rectangle_sqdist",
    "segment_segment_sqdist",
    "sphere_rectangle_batch",
    "sphere_sphere_batch",
]

# Pairs per NumPy chunk: the temporaries of one chunk stay in the L2 cache.
_CHUNK = 8192


# --------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------


class _Arg(NamedTuple):
    """One argument of a batch function: name, trailing shape, components, doc."""

    name: str
    trail: tuple[int, ...]
    ncomp: int
    doc: str


def _prepare(
    func: str, args: Sequence[_Arg], values: Sequence[ArrayLike]
) -> tuple[tuple[int, ...], list[Any]]:
    """Broadcast batch inputs to a common leading shape.

    Args:
        func: Function name for error messages.
        args: The function's arguments (name, trailing shape, components).
        values: The value of each argument.

    Returns:
        ``(leading_shape, comps)``; ``comps[i]`` is an ``(M, n_components)``
        array, or, when argument ``i`` is not batched (one shape against many:
        NumPy then broadcasts the scalars for free), its value as the kernels
        take it: a tuple of Python floats, or one float for a radius.

    Raises:
        GeometryError: On wrong trailing shapes or non-broadcastable inputs.
    """
    arrays = []
    leads = []
    for (name, trail, _, _), value in zip(args, values):
        arr = np.asarray(value, dtype=np.float64)
        k = len(trail)
        if arr.ndim < k or arr.shape[arr.ndim - k :] != trail:
            want = "(..., " + ", ".join(map(str, trail)) + ")" if trail else "(...)"
            raise GeometryError(f"{func}: {name} must have shape {want}, got shape {arr.shape}")
        arrays.append(arr)
        leads.append(arr.shape[: arr.ndim - k])
    try:
        lead = np.broadcast_shapes(*leads)
    except ValueError as exc:
        shapes = ", ".join(f"{a.name}{arr.shape}" for a, arr in zip(args, arrays))
        raise GeometryError(f"{func}: inputs do not broadcast: {shapes}") from exc
    m = math.prod(lead)
    comps: list[Any] = []
    for arr, lead_i, (_, trail, ncomp, _) in zip(arrays, leads, args):
        if lead_i == () and m > 1:
            values = arr.reshape(ncomp).tolist()
            comps.append(values[0] if ncomp == 1 else tuple(values))
        else:
            comps.append(np.broadcast_to(arr, lead + trail).reshape(m, ncomp))
    return lead, comps


def _run_batch(
    lead: tuple[int, ...],
    args: list[Any],
    kernel: Callable[[list[Any]], FloatArray],
) -> FloatArray:
    """Evaluate ``kernel`` over cache-sized chunks of contiguous components.

    Args:
        lead: Leading (broadcast) shape of the result.
        args: Arguments from :func:`_prepare`.
        kernel: Function of the argument values returning ``(n,)``; a value
            is a tuple of component arrays (or floats), a radius one array
            (or float).

    Returns:
        Array of shape ``lead``.
    """
    m = math.prod(lead)
    out = np.empty(m, dtype=np.float64)
    for i in range(0, m, _CHUNK):
        j = min(i + _CHUNK, m)
        values = []
        for arg in args:
            if not isinstance(arg, np.ndarray):
                values.append(arg)
            else:
                blk = arg[i:j]
                if blk.shape[1] == 1:
                    values.append(blk[:, 0])
                else:
                    values.append(tuple([blk[:, c].copy() for c in range(blk.shape[1])]))
        out[i:j] = kernel(values)
    return out.reshape(lead)


# --------------------------------------------------------------------------
# Compiled kernels (planner.ssv.compiled, numba), chosen by SSVPLAN_KERNELS
# --------------------------------------------------------------------------

#: Environment variable choosing the batch kernels, read at every call:
#: ``auto`` (the default: numba where it can be imported, else NumPy), ``numba``
#: (:mod:`planner.ssv.compiled`) or ``numpy`` (the reference evaluation of this module).
KERNELS_ENV = "SSVPLAN_KERNELS"
_compiled: Any = None  # planner.ssv.compiled once imported; False: not importable


def _compiled_module() -> Any:
    """:mod:`planner.ssv.compiled`, or None when numba cannot be imported (tried once).

    Any failure to set the kernels up (numba missing or broken, no place for its
    cache) leaves the NumPy kernels in charge, with a warning unless numba is
    simply not installed.
    """
    global _compiled
    if _compiled is None:
        try:
            from planner.ssv import compiled
        except Exception as exc:  # noqa: BLE001 (whatever numba raises: NumPy instead)
            if not (isinstance(exc, ModuleNotFoundError) and exc.name == "numba"):
                warnings.warn(f"planner.ssv: numba kernels unavailable ({exc}); using NumPy",
                              RuntimeWarning, stacklevel=3)
            compiled = False
        _compiled = compiled
    return _compiled or None


def kernel_backend() -> str:
    """The kernels the batch functions use now: ``"numba"`` or ``"numpy"``.

    :data:`KERNELS_ENV` unset, empty or ``auto``: the compiled kernels where
    numba can be imported, else the reference ones; ``numpy``: the reference
    kernels; ``numba``: the compiled ones (an error without numba).

    Returns:
        ``"numba"`` or ``"numpy"``.

    Raises:
        PlannerError: If :data:`KERNELS_ENV` has another value, or is
            ``numba`` and numba cannot be imported; or if the compiled kernels
            are chosen and ``SSVPLAN_THREADS`` (:mod:`robots.parallel`) is not
            a positive integer.
    """
    key = (*env_values(KERNELS_ENV, THREADS_ENV), _compiled)
    hit = _BACKENDS.get(key)  # (every batch call asks: the settings' answer, kept)
    if hit is not None:
        return hit
    want = (os.fsdecode(key[0]) if key[0] is not None else "").strip().lower()
    if want == "numpy":
        return "numpy"
    if want in ("", "auto"):
        backend = "numba" if _compiled_module() is not None else "numpy"
    elif want != "numba":
        raise PlannerError(f"{KERNELS_ENV} must be 'auto', 'numba' or 'numpy', got {want!r}")
    elif _compiled_module() is None:
        raise PlannerError(f"{KERNELS_ENV}=numba but numba cannot be imported "
                           "(pip install numba)")
    else:
        backend = "numba"
    if backend == "numba":
        try:
            thread_count()
        except RobotError as exc:  # the planner's own error family, the same message
            raise PlannerError(str(exc)) from None
    if len(_BACKENDS) > 64:
        _BACKENDS.clear()
    # (only valid settings: an error is raised each time; under what the import gave, so
    # a question asked before it, or after it is undone, never finds this answer)
    _BACKENDS[(*key[:2], _compiled)] = backend
    return backend


#: kernel_backend's answers, by the settings (env_values of KERNELS_ENV and THREADS_ENV, the
#: only ones that change it) and what the import of the compiled kernels gave (``_compiled``).
_BACKENDS: dict[tuple, str] = {}


# --------------------------------------------------------------------------
# The factory
# --------------------------------------------------------------------------


def _points(name: str, what: str) -> tuple[_Arg, ...]:
    """A point argument ``(..., 3)`` [m]."""
    return (_Arg(name, (3,), 3, f"{what} ``(..., 3)`` [m]."),)


def _radii(name: str, what: str) -> tuple[_Arg, ...]:
    """A radius argument ``(...)`` [m]."""
    return (_Arg(name, (), 1, f"{what} ``(...)`` [m]."),)


def _segments(a: str, b: str, what: str) -> tuple[_Arg, ...]:
    """The two end arguments of segments."""
    return _points(a, f"{what} starts") + _points(b, f"{what} ends")


def _rectangles(center: str, rotation: str, half: str, what: str) -> tuple[_Arg, ...]:
    """The centre, rotation and half-extents arguments of rectangles."""
    return (
        *_points(center, f"{what} centres"),
        _Arg(rotation, (3, 3), 9, f"{what} rotations ``(..., 3, 3)``; the columns are the "
             "local axes (orthonormal, not checked)."),
        _Arg(half, (2,), 2, f"{what} half extents ``(hx, hy)`` ``(..., 2)`` [m]."),
    )


_NOTE = (
    "Inputs broadcast against each other (e.g. one obstacle, without leading\n"
    "dimensions, against N link capsules). Values are not validated beyond\n"
    "their shapes (use the shape classes for that)."
)


def _batch_function(
    name: str, summary: str, returns: str, args: tuple[_Arg, ...], kernel: Callable[..., Any]
) -> Callable[..., FloatArray]:
    """Make a public batch function.

    Args:
        name: Function name.
        summary: First docstring line.
        returns: Docstring of the result.
        args: The arguments in signature order.
        kernel: ``kernel(values)`` on NumPy arrays; ``values`` holds one
            tuple of components per argument (a radius as its one component).

    Returns:
        The function ``name(*args)``, keywords accepted, with signature and
        Google docstring.
    """
    signature = inspect.Signature(
        [inspect.Parameter(a.name, inspect.Parameter.POSITIONAL_OR_KEYWORD,
                           annotation="ArrayLike") for a in args],
        return_annotation="FloatArray",
    )
    nargs = len(args)

    def batch(*values: ArrayLike, **named: ArrayLike) -> FloatArray:
        if named or len(values) != nargs:
            values = signature.bind(*values, **named).args
        if kernel_backend() == "numba":  # compiled kernels, see above
            return _compiled.run(name, args, values, _prepare)
        lead, comps = _prepare(name, args, values)
        return _run_batch(lead, comps, kernel)

    doc_args = "\n".join(f"    {a.name}: {a.doc}" for a in args)
    batch.__doc__ = (
        f"{summary}\n\n{_NOTE}\n\nArgs:\n{doc_args}\n\nReturns:\n    {returns}\n\n"
        "Raises:\n    GeometryError: On wrong trailing shapes or inputs that do not broadcast.\n"
    )
    batch.__name__ = batch.__qualname__ = name
    batch.__module__ = __name__
    batch.__signature__ = signature  # type: ignore[attr-defined]
    return batch


def _ssv_batch(
    pair: str,
    summary: str,
    x: tuple[_Arg, ...],
    rx: tuple[_Arg, ...],
    y: tuple[_Arg, ...],
    ry: tuple[_Arg, ...],
) -> Callable[..., FloatArray]:
    """Make the SSV distance function of a pair type, arguments ``(*x, rx, *y, ry)``.

    Args:
        pair: Pair type name (:data:`~planner.ssv.pairs.PAIR_TYPES`).
        summary: First docstring line.
        x: Core arguments of the first shapes.
        rx: Radius argument of the first shapes.
        y: Core arguments of the second shapes.
        ry: Radius argument of the second shapes.

    Returns:
        The function ``<pair>_batch``: ``sqrt(core_sqdist) - rx - ry``.
    """
    core = next(kind.core_sqdist for kind in PAIRS.values() if kind.name == pair)
    nx = len(x)

    def kernel(v: list[Any]) -> FloatArray:
        return ARRAY_OPS.sqrt(core(ARRAY_OPS, *v[:nx], *v[nx + 1 : -1])) - v[nx] - v[-1]

    return _batch_function(
        pair.replace("-", "_") + "_batch",
        summary,
        "Distances ``(...)`` [m]: core distance minus both radii, negative when overlapping.",
        x + rx + y + ry,
        kernel,
    )


def _sqdist(
    name: str, summary: str, args: tuple[_Arg, ...], core: Callable[..., Any]
) -> Callable[..., FloatArray]:
    """Make the squared-core-distance function ``name(*args)`` of kernel ``core``."""

    def kernel(v: list[Any]) -> FloatArray:
        return core(ARRAY_OPS, *v)

    return _batch_function(name, summary, "Squared distances ``(...)`` [m^2].", args, kernel)


# --------------------------------------------------------------------------
# The eleven functions
# --------------------------------------------------------------------------

sphere_sphere_batch = _ssv_batch(
    "sphere-sphere", "SSV distances of sphere pairs.",
    _points("c0", "First sphere centres"), _radii("r0", "First sphere radii"),
    _points("c1", "Second sphere centres"), _radii("r1", "Second sphere radii"),
)
capsule_sphere_batch = _ssv_batch(
    "capsule-sphere", "SSV distances capsule-sphere.",
    _segments("a", "b", "Capsule segment"), _radii("r", "Capsule radii"),
    _points("c", "Sphere centres"), _radii("rc", "Sphere radii"),
)
capsule_capsule_batch = _ssv_batch(
    "capsule-capsule", "SSV distances capsule-capsule (robot link against robot link).",
    _segments("a0", "b0", "First capsule segment"), _radii("r0", "First capsule radii"),
    _segments("a1", "b1", "Second capsule segment"), _radii("r1", "Second capsule radii"),
)
capsule_rectangle_batch = _ssv_batch(
    "capsule-rectangle", "SSV distances capsule-rectangle.",
    _segments("a", "b", "Capsule segment"), _radii("r", "Capsule radii"),
    _rectangles("center", "rotation", "half_extents", "Rectangle"), _radii("rr", "Rectangle radii"),
)
sphere_rectangle_batch = _ssv_batch(
    "sphere-rectangle", "SSV distances sphere-rectangle.",
    _points("c", "Sphere centres"), _radii("r", "Sphere radii"),
    _rectangles("center", "rotation", "half_extents", "Rectangle"), _radii("rr", "Rectangle radii"),
)
rectangle_rectangle_batch = _ssv_batch(
    "rectangle-rectangle", "SSV distances rectangle-rectangle.",
    _rectangles("c0", "rot0", "h0", "First rectangle"), _radii("r0", "First rectangle radii"),
    _rectangles("c1", "rot1", "h1", "Second rectangle"), _radii("r1", "Second rectangle radii"),
)

point_segment_sqdist = _sqdist(
    "point_segment_sqdist", "Squared distances point-segment (core kernel of Fig. 2).",
    _points("p", "Points") + _segments("a", "b", "Segment"),
    sqdist_point_segment,
)
segment_segment_sqdist = _sqdist(
    "segment_segment_sqdist", "Squared distances segment-segment (core kernel of Fig. 3).",
    _segments("p0", "p1", "First segment") + _segments("q0", "q1", "Second segment"),
    sqdist_segment_segment,
)
point_rectangle_sqdist = _sqdist(
    "point_rectangle_sqdist", "Squared distances point-rectangle.",
    _points("p", "Points") + _rectangles("center", "rotation", "half_extents", "Rectangle"),
    sqdist_point_rect,
)
segment_rectangle_sqdist = _sqdist(
    "segment_rectangle_sqdist",
    "Squared distances segment-rectangle (core kernel of Fig. 4; 0 where the segment "
    "crosses the plate).",
    _segments("a", "b", "Segment") + _rectangles("center", "rotation", "half_extents", "Rectangle"),
    sqdist_segment_rect,
)
rectangle_rectangle_sqdist = _sqdist(
    "rectangle_rectangle_sqdist", "Squared distances between core rectangles.",
    _rectangles("c0", "rot0", "h0", "First rectangle")
    + _rectangles("c1", "rot1", "h1", "Second rectangle"),
    sqdist_rect_rect,
)

#: The SSV distance batch function of each pair type, in pair type order.
SSV_BATCH: dict[str, Callable[..., FloatArray]] = {
    "sphere-sphere": sphere_sphere_batch,
    "capsule-sphere": capsule_sphere_batch,
    "capsule-capsule": capsule_capsule_batch,
    "capsule-rectangle": capsule_rectangle_batch,
    "sphere-rectangle": sphere_rectangle_batch,
    "rectangle-rectangle": rectangle_rectangle_batch,
}
