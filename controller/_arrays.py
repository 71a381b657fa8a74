"""Input checking shared by the array kernels: checked once at the boundary."""

from __future__ import annotations

import numpy as np

from fieldplan import FieldplanError


class ModelInputError(FieldplanError):
    """An argument of a model function has the wrong shape or a non-finite value."""


def as_samples(name: str, value, *, allow_inf: bool = False) -> np.ndarray:
    """``value`` as a float array of shape () or (N,); raises ModelInputError otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name}: expected numbers, got {type(value).__name__}") from None
    if arr.ndim > 1:
        raise ModelInputError(f"{name}: expected a scalar or an array of shape (N,), got shape {arr.shape}")
    if np.isnan(arr).any() if allow_inf else not np.isfinite(arr).all():
        bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
        i = int(np.flatnonzero(np.atleast_1d(bad))[0])
        raise ModelInputError(f"{name}: expected finite values, got {np.atleast_1d(arr)[i]!r} at index {i}")
    return arr


def broadcast_samples(**named) -> tuple[np.ndarray, ...]:
    """Check each argument with :func:`as_samples` and broadcast them to one shape."""
    arrays = [as_samples(k, v) for k, v in named.items()]
    try:
        return tuple(np.broadcast_arrays(*arrays))
    except ValueError:
        shapes = ", ".join(f"{k} {a.shape}" for k, a in zip(named, arrays))
        raise ModelInputError(f"expected arrays of one length N (or scalars), got {shapes}") from None


def as_rows(name: str, value, width: int) -> np.ndarray:
    """``value`` as a float array of shape (width,) or (N, width), all finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name}: expected numbers, got {type(value).__name__}") from None
    if arr.ndim not in (1, 2) or arr.shape[-1] != width:
        raise ModelInputError(f"{name}: expected shape ({width},) or (N, {width}), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ModelInputError(f"{name}: expected finite values, got non-finite entries")
    return arr
