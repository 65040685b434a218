"""Input checks shared by the numpy-only modules: finite numbers and fixed-shape points."""

from __future__ import annotations

import math

import numpy as np


def finite_scalar(value: object, name: str, error: type[Exception] = ValueError) -> float:
    """``value`` as a finite float, else ``error`` naming ``name``."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(x):
        raise error(f"{name} must be finite, got {x}")
    return x


def finite_point(
    value: object,
    name: str,
    shape: tuple[int, ...],
    what: str,
    error: type[Exception] = ValueError,
) -> np.ndarray:
    """``value`` as a finite float array of ``shape``, else ``error``.

    ``what`` describes the expected value in the message, e.g. ``"a (3,) position [m]"``.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be {what}, got {value!r}") from exc
    if arr.shape != shape:
        raise error(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name} must be finite, got {arr.tolist()}")
    return arr
