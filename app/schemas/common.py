"""What every schema shares: the strict base model, the error answer, the limits of one request, the
validity warnings and the arrays of operating points (SI units, every field documents its unit)."""

from __future__ import annotations

import dataclasses
import enum
import sys
import types
import typing
from collections import abc
from typing import Annotated, Any, ClassVar, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, create_model, model_validator
from pydantic_core import PydanticUndefined

from ..quantities import MAX_GAUGE, MAX_LENGTH, MIN_GAUGE, MIN_LENGTH, QUANTITIES

MAX_POINTS = 100_000
"""Largest array accepted in one request (operating points, histories)."""
MAX_SAMPLES = 20_001
"""Largest number of output samples of a time response."""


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
PlateDistance = Annotated[float, Field(ge=MIN_LENGTH, le=MAX_LENGTH)]
"""A plate distance of an array (operating points, recorded runs) [m]."""
RecordedTime = Annotated[float, Field(ge=-MAX_RECORDED_TIME, le=MAX_RECORDED_TIME)]
"""A sample time of a recorded run [s]."""

LengthArray = Annotated[list[PlateDistance],
                        Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]
PressureArray = Annotated[list[Pressure], Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]


Mode = Literal["tension", "compression_a", "compression_b"]
"""An operating mode: which chambers the supply fills."""
CompressionMode = Literal["compression_a", "compression_b"]


def quantity_field(name: str, default: Any = PydanticUndefined, *, bounded: bool = True, **extra: Any) -> Any:
    """The ``Field`` of quantity ``name`` of :data:`app.quantities.QUANTITIES`: its description and, unless
    ``bounded`` is false (a response's field), its bounds; ``extra`` are further ``Field`` arguments."""
    quantity = QUANTITIES[name]
    return Field(default, description=quantity.description, **(quantity.bounds if bounded else {}), **extra)


def mirror(source: type, model_name: str, group: str, *, base: type[BaseModel] = BaseModel, request: bool = True,
           exclude: tuple[str, ...] = (), types: dict[str, Any] | None = None, required: tuple[str, ...] = (),
           fields: dict[str, tuple[Any, Any]] | None = None) -> type[BaseModel]:
    """A model with the fields of the library dataclass ``source``, in its order, with its types and (for a
    request) its defaults; each field that is a quantity ``group.field`` of :data:`app.quantities.QUANTITIES`
    takes its description and, for a request, its bounds. A response's fields are all required.

    ``exclude``: fields left out; ``types``: a field's type in the API instead of the library's (a Literal
    for a str); ``required``: fields the API requires though the library has a default; ``fields``: a
    field's (type, Field) given whole, kept in the library's place."""
    hints = typing.get_type_hints(source)
    definitions = {}
    for f in dataclasses.fields(source):
        if f.name in exclude:
            continue
        if fields and f.name in fields:
            definitions[f.name] = fields[f.name]
            continue
        has_default = request and f.name not in required and f.default is not dataclasses.MISSING
        default = f.default if has_default else PydanticUndefined
        key = f"{group}.{f.name}"
        info = quantity_field(key, default, bounded=request) if key in QUANTITIES else Field(default)
        definitions[f.name] = ((types or {}).get(f.name, hints[f.name]), info)
    return create_model(model_name, __base__=base, __module__=sys._getframe(1).f_globals["__name__"], **definitions)


class Builds(Strict):
    """A request that builds a library object (``build()``), which checks it: a physically impossible
    request is refused with the library's message, naming the field."""

    @model_validator(mode="after")
    def _physical(self):
        self.build()
        return self

    def build(self):
        raise NotImplementedError


def unique_names(items: list, why: str = "") -> list:
    """``items`` (effects) if no name is listed twice; else ValueError naming them, followed by ``why``."""
    names = [e.name for e in items]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"names {twice} more than once{why}")
    return items


def check_same_length(model, names: tuple[str, ...], reference: str, why: str = "") -> None:
    """ValueError if a field of ``names`` that is given has another length than ``reference``."""
    n = len(getattr(model, reference))
    for name in names:
        values = getattr(model, name)
        if values is not None and len(values) != n:
            raise ValueError(f"`{name}` has {len(values)} values but `{reference}` has {n}{why}")


def check_increasing(t: list[float] | None) -> None:
    """ValueError naming the first sample time of ``t`` [s] that does not follow the one before."""
    k = next((j for j in range(1, len(t)) if t[j] <= t[j - 1]), None) if t else None
    if k is not None:
        raise ValueError(f"`t` must be strictly increasing: t[{k}] = {t[k]!r} s follows t[{k - 1}] = {t[k - 1]!r} s")



def check_one_of(model, first: str, second: str) -> None:
    """ValueError unless exactly one of the fields ``first`` and ``second`` is given."""
    if (getattr(model, first) is None) == (getattr(model, second) is None):
        raise ValueError(f"give exactly one of `{first}` and `{second}`")
