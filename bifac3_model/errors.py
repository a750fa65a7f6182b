"""Exceptions and input validation shared by the whole library.

Every error raised for bad input is a :class:`ValueError` subclass whose message names
the argument (in backticks) and the physical reason, following SciPy's style.
"""

from __future__ import annotations

import sys

import numpy as np

from .constants import P_ATM


class Bifac3Error(Exception):
    """Base class of every exception raised by :mod:`bifac3_model`."""


class InvalidInputError(Bifac3Error, ValueError):
    """An argument is not a finite number, has the wrong shape, or is physically impossible."""

    def __init__(self, argument: str, reason: str):
        self.argument = argument
        self.reason = reason
        super().__init__(f"`{argument}` {reason}")


class GeometryError(InvalidInputError):
    """The geometry cannot be built (radii out of order, non-positive lengths...)."""


class ModelDomainError(InvalidInputError):
    """The operating point lies outside the domain where the model is defined."""


class SolverError(Bifac3Error, RuntimeError):
    """A numerical solver failed; the message carries the solver's own message."""


class ComputeBudgetError(SolverError):
    """A computation exceeded the wall-clock budget its caller set."""


_FLOAT_MAX = sys.float_info.max


_NOT_NUMBERS = {"b": "booleans (True/False)", "U": "text", "S": "text", "M": "dates", "m": "time differences",
                "c": "complex numbers", "V": "structured records"}
"""Array kinds that numpy would turn into floats (or refuse with its own words), named for the message."""


def _objects_as_float(name: str, arr: np.ndarray) -> np.ndarray:
    """An object array (mixed Python values, Decimals, huge ints...) as floats, refusing text, booleans
    and None, which numpy would turn into numbers or NaN without a word."""
    for i, x in enumerate(arr.flat):
        if x is None or isinstance(x, (str, bytes, bool, np.bool_)):
            where = f" at index {i}" if arr.ndim else ""
            raise InvalidInputError(name, f"must be a number or an array of numbers; found {x!r}{where}")
    return np.asarray(arr, dtype=float)


def as_float_array(name: str, value) -> np.ndarray:
    """Return ``value`` as a float array (not checked further), raising if it is not numbers: text,
    booleans, dates, complex numbers and masked values are refused, not converted."""
    try:
        if isinstance(value, np.ma.MaskedArray) and np.ma.getmask(value).any():
            raise InvalidInputError(name, f"has {int(np.ma.count_masked(value))} masked values: fill them "
                                          "(numpy.ma.filled) or leave those points out")
        arr = np.asarray(value)
        if arr.dtype == np.float64:
            return arr
        kind = arr.dtype.kind
        if kind in _NOT_NUMBERS:
            raise InvalidInputError(name, f"must be a number or an array of numbers; got {_NOT_NUMBERS[kind]}")
        return _objects_as_float(name, arr) if kind == "O" else arr.astype(float)
    except OverflowError:  # a Python int beyond the float range
        raise InvalidInputError(name, f"must be finite; found an integer beyond the float range (|x| > "
                                      f"{_FLOAT_MAX:.4g})") from None
    except InvalidInputError:  # ours, above
        raise
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(name, f"must be a number or an array of numbers ({exc})") from None


def as_finite_array(name: str, value) -> np.ndarray:
    """Return ``value`` as a float array, raising if any element is NaN or infinite."""
    arr = as_float_array(name, value)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = np.argwhere(bad)[0]
        where = _at(idx) if arr.ndim else ""
        raise InvalidInputError(name, f"must be finite; found {float(arr[tuple(idx)])!r}{where}")
    return arr


def as_finite_float(name: str, value) -> float:
    """A finite scalar as a Python float (an array of one element too, as ``float()`` takes it)."""
    if type(value) in (float, int) and -_FLOAT_MAX <= value <= _FLOAT_MAX:  # the common case, without an array
        return float(value)
    return float(as_finite_array(name, value))


def as_positive(name: str, value) -> float:
    """A finite, strictly positive scalar."""
    if type(value) in (float, int) and 0 < value <= _FLOAT_MAX:  # the common case, without an array
        return float(value)
    arr = as_finite_array(name, value)
    if arr.ndim != 0:
        raise InvalidInputError(name, "must be a scalar")
    if arr <= 0:
        raise InvalidInputError(name, f"must be positive; got {float(arr)!r}")
    return float(arr)


def as_gauge_pressure(name: str, value) -> np.ndarray:
    """Gauge pressure array [Pa]; absolute pressure must stay positive (p > -P_atm)."""
    arr = as_finite_array(name, value)
    low = arr <= -P_ATM
    if low.any():
        first = np.argwhere(low)[0]
        where = _at(first) if arr.ndim else ""
        raise InvalidInputError(
            name,
            f"is a gauge pressure of {float(arr[tuple(first)])!r} Pa{where}, below -1 atm "
            f"({-P_ATM:.0f} Pa): the absolute pressure would be zero or negative",
        )
    return arr


def first_index(mask: np.ndarray) -> str:
    """' at index (i, ...)' for the first True element of ``mask`` ('' for a scalar)."""
    if mask.ndim == 0:
        return ""
    return _at(np.argwhere(mask)[0])


def _at(index) -> str:
    """The position of an array element for a message: 'at index 3' in 1-D (not Python's '(3,)'),
    'at index (1, 2)' in more dimensions."""
    index = tuple(int(i) for i in index)
    return f" at index {index[0]}" if len(index) == 1 else f" at index {index}"
