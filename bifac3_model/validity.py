"""Validity of an operating point: named warnings a caller can show (MODEL_NOTES)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PRESSURE_TOLERANCE_FRACTION = 0.01
PRESSURE_TOLERANCE_FLOOR = 200.0
"""Pressure comparisons of the warnings (p_e > p_i, p_c > p_i, p_e < 0) allow this fraction of the
pressure scale (the supply pressure of a time response, the largest chamber pressure of a
characteristic), and at least the floor [Pa]: a closed chamber squeezed by the plate's motion before
a step (456 Pa in the default load simulation), or two chambers equalising towards one supply
(1e-8 Pa at steady state), is no reversal, and a warning must not appear or vanish with the
sampling because of it."""


@dataclass(frozen=True)
class ValidityWarning:
    """A model assumption that fails at some operating points.

    Attributes
    ----------
    code : stable identifier (``phi_past_half_circle``, ``intermediate_collapse``,
        ``pressure_reversal``, ``membranes_touching``, ``left_domain``...).
    message : a sentence for the user.
    count : number of points concerned.  indices : the first (at most 20) flat indices.
    ranges : every stretch of consecutive points concerned, as (first, last) values of ``axis``.
    axis : what ranges are measured in: ``"L"`` [m], ``"t"`` [s], or ``"index"`` (the points' order).
    """

    code: str
    message: str
    count: int
    indices: tuple[int, ...]
    ranges: tuple[tuple[float, float], ...] = ()
    axis: str = "index"


def _warning(code: str, message: str, mask: np.ndarray, along=None, axis: str = "index") -> ValidityWarning | None:
    mask = np.asarray(mask, dtype=bool).reshape(-1)
    idx = np.flatnonzero(mask)
    if not idx.size:
        return None
    gap = np.diff(idx) > 1  # stretches of consecutive flagged points
    starts = idx[np.concatenate(([True], gap))]
    ends = idx[np.concatenate((gap, [True]))]
    if along is None:  # the points' order
        first, last = starts.astype(float), ends.astype(float)
    else:
        x = np.asarray(along, float).reshape(-1)
        x = np.full(mask.size, x[0]) if x.size == 1 else x
        first, last = x[starts], x[ends]
    ranges = tuple(zip(first.tolist(), last.tolist(), strict=True))  # whole arrays to Python floats at once
    return ValidityWarning(code, message, int(idx.size), tuple(idx[:20].tolist()), ranges,
                           axis if along is not None else "index")


def check_validity(L, p_c, p_i, p_e, geometry, params=None, *, along=None, axis: str = "L",
                   pressure_scale: float | None = None) -> list[ValidityWarning]:
    """Every model assumption that fails at the given operating points.

    Parameters
    ----------
    L : plate distance [m].  p_c, p_i, p_e : gauge pressures [Pa].
    geometry : :class:`~bifac3_model.geometry.Geometry` or ``SimplifiedGeometry``.
    params : identified parameters; their angle corrections shift the half-circle limit.
    along, axis : the points' abscissa for the warnings' ranges (default: L, ``"L"``); a time
        response passes its times and ``"t"``.
    pressure_scale : [Pa] the scale of the pressure tolerance (PRESSURE_TOLERANCE_FRACTION of it,
        at least PRESSURE_TOLERANCE_FLOOR): the largest |chamber pressure|, or ``pressure_scale``
        (a time response's supply pressure) if larger.

    Returns
    -------
    list of ValidityWarning, empty when every point is inside the model's assumptions:

    * ``phi_past_half_circle`` - a loaded membrane's angle exceeds pi/2 (L/L_f < 2/pi for the
      ideal model): the arc is more than a half circle and its tensile term changes sign.
    * ``intermediate_collapse`` - p_e > p_i: hypothesis 3 fails, the intermediate membrane
      collapses and the model no longer describes the actuator.
    * ``pressure_reversal`` - p_c > p_i or p_e < 0: a membrane bulges the other way than in the
      design shape; the force keeps |dp| (fibres only pull), the volumes keep the design shape.
    * ``membranes_touching`` - the geometry is impossible: the central membrane's inward bulge
      reaches the axis, or a reversed bulge reaches the neighbouring membrane.
    """
    from .forces import _fibre_angles, operating_points
    from .geometry import membrane_sag

    op = operating_points(L, p_c, p_i, p_e, geometry)
    g = geometry
    if along is None:
        along = op.L
    scale = max([float(np.max(np.abs(x))) for x in (op.p_c, op.p_i, op.p_e) if np.size(x)]
                + [abs(float(pressure_scale or 0.0))])
    tol = max(PRESSURE_TOLERANCE_FLOOR, PRESSURE_TOLERANCE_FRACTION * scale)
    c_e = params.c_e if params is not None else 0.0
    c_c = params.c_c if params is not None else 0.0
    phi_e, phi_c = _fibre_angles(op.L, g)  # phi once when the fibres are equal
    dp_c = op.p_i - op.p_c
    loaded_e, loaded_c = np.abs(op.p_e) > tol, np.abs(dp_c) > tol
    found = [
        _warning(
            "phi_past_half_circle",
            "the membrane angle exceeds pi/2 (L/L_f below 2/pi for the ideal model): the arc is more "
            "than a half circle and the membrane pushes the plates apart; the model's shape "
            "hypothesis is stretched beyond what the paper validated",
            ((phi_e + c_e > np.pi / 2) & loaded_e) | ((phi_c + c_c > np.pi / 2) & loaded_c), along, axis,
        ),
        _warning(
            "intermediate_collapse",
            "p_e > p_i: the intermediate membrane collapses (hypothesis 3 fails); the forces and "
            "volumes computed here do not describe the actuator",
            op.p_e > op.p_i + tol, along, axis,
        ),
        _warning(
            "pressure_reversal",
            "a membrane pressure difference is reversed (p_c > p_i, or p_e below ambient): the "
            "membrane bulges the other way; its fibres still pull (|dp| is used) but the chamber "
            "volumes keep the design shape",
            (dp_c < -tol) | (op.p_e < -tol), along, axis,
        ),
    ]
    sag_c = membrane_sag(phi_c, g.L_fc)
    sag_e = sag_c if phi_e is phi_c and np.array_equal(g.L_fe, g.L_fc) else membrane_sag(phi_e, g.L_fe)
    touching = (
        ((dp_c > tol) & (sag_c >= g.r_c))  # inward bulge of the central membrane reaches the axis
        | ((dp_c < -tol) & (sag_c >= g.r_i - g.r_c))  # outward bulge reaches the intermediate membrane
        | ((op.p_e < -tol) & (sag_e >= g.r_e - g.r_i))  # inward external bulge reaches it
    )
    found.append(
        _warning(
            "membranes_touching",
            "a membrane's bulge reaches the axis or a neighbouring membrane: the geometry of the "
            "model is impossible at these points",
            touching, along, axis,
        )
    )
    return [w for w in found if w is not None]


def on_samples(warning: ValidityWarning, x) -> ValidityWarning:
    """``warning`` found on a finer grid, its count and indices taken on the samples ``x`` (same
    axis) that fall in its ranges; the ranges stay those of the finer grid, so that a warning does
    not appear or vanish with the sampling (its count may then be 0)."""
    idx = np.flatnonzero(covered(warning, x))
    return ValidityWarning(warning.code, warning.message, int(idx.size), tuple(int(i) for i in idx[:20]),
                           warning.ranges, warning.axis)


def covered(warning: ValidityWarning, x) -> np.ndarray:
    """Which of the points ``x`` (on the warning's axis) fall in one of its ranges (boolean mask)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    inside = np.zeros(x.size, dtype=bool)
    for a, b in warning.ranges:
        inside |= (x >= min(a, b)) & (x <= max(a, b))
    return inside
