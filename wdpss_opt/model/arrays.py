"""Numeric arguments: one conversion for every public entry point of the model and above.

``np.asarray(x, dtype=float)`` is not enough at an API edge: it raises a bare ``ValueError`` /
``TypeError`` for text or ragged lists and silently drops the imaginary part of complex
numbers (a wrong answer). :func:`real_array` turns anything that is not an array of real
numbers into an :class:`~wdpss_opt.errors.InputError` naming the argument; float64 arrays pass
through untouched (the hot paths pay one type check).

:func:`nonfinite_error` explains a non-finite model output: a wire of zero length at the pose
(its joint on its base point: the wire direction is undefined), or inputs so large that the
results overflow.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

_KINDS = {"U": "text", "S": "bytes", "c": "complex numbers", "b": "booleans", "M": "dates"}


def real_array(name: str, x) -> np.ndarray:
    """``x`` as a float64 array, or :class:`InputError` naming ``name`` (text, complex numbers,
    booleans, ragged lists, objects that are not numbers, None)."""
    if type(x) is np.ndarray and x.dtype == np.float64:
        return x
    if x is None:
        raise InputError(f"{name}: expected numbers, got None")
    try:
        a = np.asarray(x)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{name}: expected an array of numbers ({exc})") from None
    kind = a.dtype.kind
    if kind in "fiu":
        return a.astype(np.float64, copy=False)
    if kind == "O":
        try:
            return a.astype(np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InputError(f"{name}: expected an array of numbers ({exc})") from None
    what = _KINDS.get(kind, f"dtype {a.dtype}")
    raise InputError(f"{name}: expected real numbers, got {what}")


def zero_length_wires(robot, X: np.ndarray) -> list[tuple[int, int]]:
    """(pose index, wire index) of every wire of length zero at the poses X (N, 6), in pose
    order (lengths from :func:`~wdpss_opt.model.kinematics.lengths_and_structure_np`, the
    operations of the CasADi model; poses with NaN or inf have none)."""
    from .kinematics import lengths_and_structure_np

    P = np.atleast_2d(np.asarray(X, dtype=float))
    with np.errstate(all="ignore"):
        ell = lengths_and_structure_np(robot.geometry, P, structure=False).lengths
    k, i = np.nonzero(ell.T == 0.0)
    return [(int(a), int(b)) for a, b in zip(k, i, strict=True)]


def nonfinite_error(robot, what: str, X) -> InputError:
    """The error for a non-finite result of ``what`` at the pose(s) ``X`` ((6,) or (N, 6), or
    None): names the first wire of zero length if there is one, else the overflow."""
    if X is not None:
        P = np.atleast_2d(np.asarray(X, dtype=float))
        zero = zero_length_wires(robot, P)
        if zero:
            k, i = zero[0]
            name = robot.geometry.wire_names[i]
            at = f"pose {P[k].tolist()}" + (
                f" (pose {k} of {P.shape[0]})" if P.shape[0] > 1 else ""
            )
            err = InputError(
                f"X: wire {name} has length zero at {at}: its joint lies on its base point, so "
                f"its direction (and {what}) is undefined"
            )
            err.wire = name
            err.wire_index = i
            err.pose_index = k
            return err
    return InputError(f"{what}: the result is not finite: the inputs are too large to compute it")
