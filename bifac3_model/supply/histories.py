"""Supply-pressure and external-force histories: functions of time with known breakpoints.

Each history is a small frozen object, callable on a time array [s], returning a gauge
pressure [Pa] (or a force [N] for an external load). ``breakpoints`` lists the times where
the history or its slope jumps, so that the integrator never steps across a discontinuity.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError, as_finite_array


class History:
    """Base class: ``history(t)`` evaluates, ``breakpoints`` lists the discontinuities [s]."""

    breakpoints: tuple[float, ...] = ()

    def __call__(self, t):  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class Constant(History):
    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", float(as_finite_array("value", self.value)))

    def __call__(self, t):
        return np.full(np.shape(t), self.value) if np.ndim(t) else self.value


@dataclass(frozen=True)
class Step(History):
    """``initial`` before ``time``, ``final`` from ``time`` on."""

    final: float
    initial: float = 0.0
    time: float = 0.0

    def __post_init__(self) -> None:
        for name in ("final", "initial", "time"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.time,)

    def __call__(self, t):
        return np.where(np.asarray(t) >= self.time, self.final, self.initial) if np.ndim(t) else (
            self.final if t >= self.time else self.initial)


@dataclass(frozen=True)
class Ramp(History):
    """Linear from ``initial`` at ``start`` to ``final`` at ``end``, constant outside."""

    initial: float
    final: float
    start: float
    end: float

    def __post_init__(self) -> None:
        for name in ("initial", "final", "start", "end"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))
        if not self.end > self.start:
            raise InvalidInputError("end", f"must be later than `start` ({self.start!r} s); got {self.end!r} s")

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start, self.end)

    def __call__(self, t):
        return np.interp(t, [self.start, self.end], [self.initial, self.final])


@dataclass(frozen=True)
class Sine(History):
    """mean + amplitude sin(2 pi frequency (t - start) + phase) from ``start``; ``mean`` before."""

    mean: float
    amplitude: float
    frequency: float
    phase: float = 0.0
    start: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mean", "amplitude", "frequency", "phase", "start"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))
        if self.frequency <= 0:
            raise InvalidInputError("frequency", f"must be positive; got {self.frequency!r} Hz")

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start,)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        wave = self.mean + self.amplitude * np.sin(2 * np.pi * self.frequency * (t - self.start) + self.phase)
        out = np.where(t >= self.start, wave, self.mean + self.amplitude * np.sin(self.phase))
        return out if out.ndim else float(out)


@dataclass(frozen=True)
class Table(History):
    """Piecewise-linear through (times [s], values); constant before the first and after the last."""

    times: tuple[float, ...] = field(default=())
    values: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        t = as_finite_array("times", self.times)
        v = as_finite_array("values", self.values)
        if t.ndim != 1 or t.size < 1 or t.shape != v.shape:
            raise InvalidInputError("values", f"must be a list as long as `times` ({t.size}); got {v.size}")
        if (np.diff(t) <= 0).any():
            raise InvalidInputError("times", "must be strictly increasing")
        object.__setattr__(self, "times", tuple(t.tolist()))
        object.__setattr__(self, "values", tuple(v.tolist()))

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return self.times

    def __call__(self, t):
        return np.interp(t, self.times, self.values)
