"""What every schema shares: the strict base model, the error answer, the limits of one request, the
validity warnings and the arrays of operating points (SI units, every field documents its unit)."""

from __future__ import annotations

import enum
import types
import typing
from collections import abc
from typing import Annotated, Any, ClassVar, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

import bifac3_model as bm

MAX_POINTS = 100_000
"""Largest array accepted in one request (operating points, histories)."""
MAX_SAMPLES = 20_001
"""Largest number of output samples of a time response."""
MAX_SIMULATED_TIME = 5.0
"""Longest simulated time of one load simulation [s]."""


MAX_JSON_DEPTH = 32
"""Deepest nesting accepted in free-form JSON (a design's `results`); deeper gets 422 (300 levels
made the store's serialiser fail with 500)."""


def _has_nul(value) -> bool:
    """A NUL character in a string or a list's strings (one level: nested models check their own
    fields; free-form JSON is walked by :func:`plain_json`)."""
    if isinstance(value, str):
        return "\x00" in value
    if isinstance(value, list | tuple):
        if set(map(type, value)) <= _NOT_STRINGS:  # a list of numbers, looked at in C (200 points: 9 us, not 160)
            return False
        return any(isinstance(v, str) and "\x00" in v for v in value)
    return False


_NOT_STRINGS = {float, int, bool, type(None), list, dict}


def plain_json(value, name: str):
    """Free-form JSON as the API accepts it everywhere: at most MAX_JSON_DEPTH levels, finite
    numbers (NaN and infinity refused as in every other field, not stored as null), no NUL in a
    string. Walked without recursion. Returns ``value``; raises ValueError naming ``name``."""
    stack = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            raise ValueError(f"`{name}` is nested more than {MAX_JSON_DEPTH} levels deep")
        if isinstance(v, float) and v != v or isinstance(v, float) and v in (float("inf"), float("-inf")):
            raise ValueError(f"`{name}` holds {v!r}: JSON has no NaN or infinity; give null or a number")
        if isinstance(v, str) and "\x00" in v:
            raise ValueError(f"`{name}` holds a string with a NUL character (\\0)")
        if isinstance(v, dict):
            for k, item in v.items():
                if "\x00" in str(k):
                    raise ValueError(f"`{name}` holds a key with a NUL character (\\0)")
                stack.append((item, depth + 1))
        elif isinstance(v, list | tuple):
            stack.extend((item, depth + 1) for item in v)
    return value


def _may_hold_text(annotation) -> bool:
    """Whether a field of this type accepts a free string, or a list of them (what :func:`_has_nul`
    looks into): a number, a bool, a literal, an enum, a dict or a nested model does not (a string
    there fails the field's own validation, and a nested model checks its own fields). Unknown
    types count as text."""
    if annotation in (str, Any, object):
        return True
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return False
    if origin is Annotated:
        return _may_hold_text(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType, list, tuple, set, frozenset, abc.Sequence):
        return any(_may_hold_text(a) for a in typing.get_args(annotation) if a is not Ellipsis)
    if origin is dict or annotation is type(None):
        return False
    if isinstance(annotation, type) and issubclass(annotation, (bool, int, float, enum.Enum, BaseModel, dict)):
        return False
    return True


def no_nul_text(value: str) -> str:
    """A query parameter's text without a NUL character (the store cannot keep one)."""
    if "\x00" in value:
        raise ValueError("contains a NUL character (\\0), which no field accepts")
    return value


Text = Annotated[str, AfterValidator(no_nul_text)]
"""Free text outside a body model (a query parameter), refused with a NUL as the models' strings are."""


class Strict(BaseModel):
    """Base: unknown fields rejected, NaN and infinity rejected (JSON has neither), and no NUL
    character in any string (PostgreSQL cannot store one: a name with it answered 500)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)
    _text_fields: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs):
        super().__pydantic_init_subclass__(**kwargs)
        # the fields a NUL could reach the store through; the 200-point arrays of /forces are not
        # looked at (a tenth of its validation time)
        cls._text_fields = frozenset(name for name, field in cls.model_fields.items()
                                     if _may_hold_text(field.annotation))

    @model_validator(mode="before")
    @classmethod
    def _no_nul(cls, data):
        if isinstance(data, dict):
            for key, value in data.items():
                if key in cls._text_fields and _has_nul(value):
                    raise ValueError(f"`{key}` contains a NUL character (\\0), which no field accepts")
        return data


class ErrorDetail(BaseModel):
    loc: list[str | int] = Field(description="Where the problem is: body, then the field path")
    msg: str = Field(description="What is wrong and why")
    type: str


class ErrorResponse(BaseModel):
    detail: list[ErrorDetail]


MIN_GAUGE = -bm.P_ATM + 1000.0
"""Lowest gauge pressure accepted: 1 kPa absolute."""
MAX_GAUGE = 1e8
"""Highest gauge pressure accepted [Pa]."""
MIN_LENGTH, MAX_LENGTH = 1e-6, 10.0
"""Range of a plate distance accepted [m]."""
MAX_RECORDED_TIME = 1e3
"""Largest magnitude of a sample time of a recorded run [s]."""
MAX_CAMPAIGN_VALUE = 1e9
"""Largest magnitude of a time [s] or force [N] of a static campaign."""
Pressure = Annotated[float, Field(ge=MIN_GAUGE, le=MAX_GAUGE, description="Gauge pressure [Pa]")]


class WarningOut(BaseModel):
    code: str = Field(description="Stable identifier of the failed assumption")
    message: str
    count: int = Field(description="Number of points concerned (of those returned)")
    indices: list[int] = Field(description="First (at most 20) indices of the points concerned")
    axis: Literal["L", "t", "index"] = Field(
        "index", description="What `ranges` are measured in: L [m], t [s], or the points' order")
    ranges: list[tuple[float, float]] = Field(
        default_factory=list, description="Every stretch concerned, as (first, last) values of `axis` [m or s]; "
        "a time response's are found on the solver's own fine grid, so they do not depend on the samples asked for")


_WARNING_FIELDS = tuple(WarningOut.model_fields)


def warning_objects(warnings) -> list[dict]:
    """The warnings (bifac3_model.ValidityWarning) as the JSON objects of WarningOut, its fields in its order,
    without building the models: for an answer serialised directly (/forces)."""
    return [{f: getattr(w, f) for f in _WARNING_FIELDS} for w in warnings]


def warnings_out(warnings) -> list[WarningOut]:
    return [WarningOut(**o) for o in warning_objects(warnings)]


# The big arrays stop at their first bad element (fail_fast): listing an error per element of 400 000 NaN
# takes pydantic and FastAPI seconds and most of a gigabyte.

FloatArray = Annotated[list[float], Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]
LengthArray = Annotated[list[Annotated[float, Field(ge=MIN_LENGTH, le=MAX_LENGTH)]],
                        Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]
PressureArray = Annotated[list[Pressure], Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]
