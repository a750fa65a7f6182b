"""The three operating modes (section 2, figure 4): which chambers are supplied."""

from __future__ import annotations

from .errors import InvalidInputError

MODES: dict[str, tuple[float, float, float]] = {
    # (p_c, p_i, p_e) as multiples of the supply pressure; 0 = connected to the exhaust
    "tension": (0.0, 1.0, 1.0),
    "compression_a": (1.0, 1.0, 0.0),
    "compression_b": (1.0, 1.0, 1.0),
}


def mode_pressures(mode: str, pressure: float) -> tuple[float, float, float]:
    """Gauge pressures (p_c, p_i, p_e) of ``mode`` at supply pressure ``pressure`` [Pa]."""
    if mode not in MODES:
        raise InvalidInputError("mode", f"must be one of {', '.join(MODES)}; got {mode!r}")
    return tuple(f * pressure for f in MODES[mode])
