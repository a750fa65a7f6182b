"""Validity of an operating point: named warnings a caller can show (MODEL_NOTES)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._kernels.jit import jit
from ..errors import InvalidInputError, as_float_array
from .forces import point_in_domain
from .geometry import Geometry, SimplifiedGeometry, arc_sag, contiguous_column, phi_sin_cos, require_phi_table
from .parameters import operating_points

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


MAX_INDICES = 20
"""A warning lists the flat indices of its first this many points."""


@jit
def _stretches(flags, x, counts, first, lo, hi, n_stretches) -> None:
    """For each bit k of ``flags`` (one byte per point): how many points have it (counts[k]), the first
    of them (first[k]), and the stretches of consecutive points that have it, as the values of ``x`` at
    their first and last points (lo[k, :n_stretches[k]], hi[k, :n_stretches[k]]); ``x`` holds one value
    per point, one for all, or none (the points' indices)."""
    n = flags.shape[0]
    for k in range(counts.shape[0]):
        count = 0
        m = 0
        inside = False
        for j in range(n + 1):
            on = j < n and (flags[j] >> k) & 1 == 1
            if on:
                if count < first.shape[1]:
                    first[k, count] = j
                count += 1
            if on != inside:  # a stretch starts at j, or ended at j - 1
                i = j if on else j - 1
                value = float(i) if x.shape[0] == 0 else x[i if x.shape[0] > 1 else 0]
                if on:
                    lo[k, m] = value
                else:
                    hi[k, m] = value
                    m += 1
                inside = on
        counts[k] = count
        n_stretches[k] = m


def _warnings_of(flags: np.ndarray, kinds, along, axis: str) -> list[ValidityWarning]:
    """The warnings of the points whose byte in ``flags`` has bit k set, for the k-th (code, message)
    of ``kinds``; their ranges in the values ``along`` the points (None: the points' order)."""
    flags = np.ascontiguousarray(flags, dtype=np.uint8).reshape(-1)
    n_kinds, n = len(kinds), flags.size
    x = _NO_VALUES if along is None else np.asarray(along, dtype=float).reshape(-1)
    if not (x.flags.c_contiguous and x.flags.writeable):  # compiled for writable contiguous arrays
        x = x.copy()
    if x.size not in (0, 1, n):
        raise InvalidInputError("along", f"has {x.size} values for {n} points")
    counts, n_stretches = np.empty(n_kinds, dtype=np.int64), np.empty(n_kinds, dtype=np.int64)
    first = np.empty((n_kinds, MAX_INDICES), dtype=np.int64)
    lo, hi = np.empty((n_kinds, n)), np.empty((n_kinds, n))
    _stretches(flags, x, counts, first, lo, hi, n_stretches)
    found = []
    for k, (code, message) in enumerate(kinds):
        count, m = int(counts[k]), int(n_stretches[k])
        if count:
            ranges = tuple(zip(lo[k, :m].tolist(), hi[k, :m].tolist(), strict=True))
            found.append(ValidityWarning(code, message, count, tuple(first[k, :min(count, MAX_INDICES)].tolist()),
                                         ranges, axis if along is not None else "index"))
    return found


_NO_VALUES = np.empty(0)


def validity_warning(code: str, message: str, mask: np.ndarray, along=None,
                     axis: str = "index") -> ValidityWarning | None:
    """The warning ``code`` of the points where ``mask`` is true (None where it is nowhere true)."""
    found = _warnings_of(np.asarray(mask, dtype=bool), ((code, message),), along, axis)
    return found[0] if found else None


KINDS = (
    ("phi_past_half_circle",
     "the membrane angle exceeds pi/2 (L/L_f below 2/pi for the ideal model): the arc is more "
     "than a half circle and the membrane pushes the plates apart; the model's shape "
     "hypothesis is stretched beyond what the paper validated"),
    ("intermediate_collapse",
     "p_e > p_i: the intermediate membrane collapses (hypothesis 3 fails); the forces and "
     "volumes computed here do not describe the actuator"),
    ("pressure_reversal",
     "a membrane pressure difference is reversed (p_c > p_i, or p_e below ambient): the "
     "membrane bulges the other way; its fibres still pull (|dp| is used) but the chamber "
     "volumes keep the design shape"),
    ("membranes_touching",
     "a membrane's bulge reaches the axis or a neighbouring membrane: the geometry of the "
     "model is impossible at these points"),
)
"""The (code, message) of the warnings of :func:`check_validity`, in the order of their bits."""


@jit
def _flag_points(L, p_c, p_i, p_e, design, pressure_scale, flags) -> int:
    """The byte of each point of :func:`check_validity`: bit k set when KINDS[k] applies. ``design``
    holds r_c, r_i, r_e, L_fe, L_fc, c_e, c_c in its rows, one column or one per point. Returns 1 if a
    point is outside what :func:`~bifac3_model.model.parameters.operating_points` accepts (its flags are then
    meaningless), else 0. ``require_phi_table()`` first."""
    scale = abs(pressure_scale)
    for j in range(flags.shape[0]):
        scale = max(scale, abs(p_c[j]), abs(p_i[j]), abs(p_e[j]))
    tol = max(PRESSURE_TOLERANCE_FLOOR, PRESSURE_TOLERANCE_FRACTION * scale)
    half_pi = math.pi / 2
    invalid = 0
    for j in range(flags.shape[0]):
        d = j if design.shape[1] > 1 else 0
        r_c, r_i, r_e, L_fe, L_fc, c_e, c_c = (design[0, d], design[1, d], design[2, d], design[3, d],
                                               design[4, d], design[5, d], design[6, d])
        pe, dp_c = p_e[j], p_i[j] - p_c[j]
        if not point_in_domain(L[j], min(L_fe, L_fc), p_c[j], p_i[j], pe):
            invalid = 1
        phi_e = phi_sin_cos(L[j] / L_fe)[0]
        phi_c = phi_e if L_fc == L_fe else phi_sin_cos(L[j] / L_fc)[0]
        bits = 0
        if (phi_e + c_e > half_pi and abs(pe) > tol) or (phi_c + c_c > half_pi and abs(dp_c) > tol):
            bits |= 1
        if pe > p_i[j] + tol:
            bits |= 2
        if dp_c < -tol or pe < -tol:
            bits |= 4
        sag_c = arc_sag(phi_c, L_fc)
        if ((dp_c > tol and sag_c >= r_c)  # inward bulge of the central membrane reaches the axis
                or (dp_c < -tol and sag_c >= r_i - r_c)  # outward bulge reaches the intermediate membrane
                or (pe < -tol and arc_sag(phi_e, L_fe) >= r_e - r_i)):  # inward external bulge reaches it
            bits |= 8
        flags[j] = bits
    return invalid


def check_validity(L, p_c, p_i, p_e, geometry, params=None, *, along=None, axis: str = "L",
                   pressure_scale: float | None = None) -> list[ValidityWarning]:
    """Every model assumption that fails at the given operating points.

    Parameters
    ----------
    L : plate distance [m].  p_c, p_i, p_e : gauge pressures [Pa].
    geometry : :class:`~bifac3_model.model.geometry.Geometry` or ``SimplifiedGeometry``.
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

    points = [as_float_array(n, v) for n, v in (("L", L), ("p_c", p_c), ("p_i", p_i), ("p_e", p_e))]
    if not all(a.shape == points[0].shape and a.flags.c_contiguous and a.flags.writeable for a in points):
        op = operating_points(L, p_c, p_i, p_e, geometry)  # checked and broadcast here
        points = [op.L, op.p_c, op.p_i, op.p_e]
    if along is None:
        along = points[0]
    c_e, c_c = (params.c_e, params.c_c) if params is not None else (0.0, 0.0)
    values = (geometry.r_c, geometry.r_i, geometry.r_e, geometry.L_fe, geometry.L_fc, c_e, c_c)
    if type(geometry) in (Geometry, SimplifiedGeometry):  # one design: one column
        shape, design = points[0].shape, np.array(values, dtype=float).reshape(7, 1)
    else:
        design = [np.asarray(v, dtype=float) for v in values]
        shape = np.broadcast_shapes(points[0].shape, *(a.shape for a in design))
        design = np.stack([contiguous_column(a, shape) for a in design])
    flags = np.empty(shape, dtype=np.uint8)
    require_phi_table()
    if _flag_points(*(contiguous_column(a, shape) for a in points), design, float(pressure_scale or 0.0),
                    flags.reshape(-1)):
        operating_points(L, p_c, p_i, p_e, geometry)  # raises the error that names the argument
    return _warnings_of(flags, KINDS, along, axis)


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
