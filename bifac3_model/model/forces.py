"""Force-equilibrium block: simplified (eq. 12), ideal (eq. 16) and identified (eq. 21) models.

Sign convention (figure 10): a tensile force, pulling the plates together, is positive.
All pressures ``p_*`` are gauge [Pa]; lengths [m]; forces [N].

Decision on the sign of the membrane pressure difference
--------------------------------------------------------
Eq. (9) gives the axial pull of a fibre-reinforced membrane, pi r L_f cos(phi)/phi * dp, for a
membrane that the pressure difference dp pushes one way (central membrane inwards,
dp = p_i - p_c; external membrane outwards, dp = p_e). A fibre can only pull: when the
difference reverses, the membrane bulges the other way with the same arc geometry (eqs. (6)-(8)
do not depend on the side) and still pulls the plates together. This library therefore uses
|dp| in eq. (9). In the paper's operating modes (p_i >= p_c, p_e >= 0) this is eq. (16) exactly;
a reversal is reported by :func:`bifac3_model.model.validity.check_validity` as
``pressure_reversal``.
"""

from __future__ import annotations

import hashlib
import math
import threading
from functools import lru_cache

import numpy as np

from .._kernels import threads
from .._kernels.jit import jit
from ..constants import P_ATM
from ..errors import (
    InvalidInputError,
    ModelDomainError,
    as_finite_float,
    as_float_array,
    first_index,
)
from .geometry import (
    Geometry,
    SimplifiedGeometry,
    contiguous_column,
    elementwise,
    inverse_sinc,
    phi_sin_cos,
    require_phi_table,
    sin_cos,
)
from .parameters import NO_CORRECTION, AnyGeometry, IdentifiedParameters, OperatingPoints, operating_points


def cos_over_angle(angle) -> np.ndarray:
    """cos(a)/a, the shape factor of eq. (9) [1/rad]."""
    with np.errstate(divide="ignore"):
        return np.cos(angle) / angle


# --- eqs. (9), (10), (18) and (21), written once -------------------------------------------
#
# Compiled functions of scalars (numba, see :mod:`bifac3_model._kernels.jit`): the fused kernel below evaluates eq. (21)
# point by point in one pass over its inputs (no array temporaries; the loop of one design
# vectorised by LLVM), and the numpy-facing functions run the same code over arrays.

_TWO_OVER_SQRT_PI = 2.0 / math.sqrt(math.pi)


@jit(inline=True)
def noise_abs(x: float, sigma: float) -> float:
    """:func:`noise_corrected_abs` of one value, compiled."""
    if sigma > 0.0:
        return abs(x) - _TWO_OVER_SQRT_PI * sigma * math.exp(-0.5 * (x / sigma) ** 2)
    return abs(x)


@jit(inline=True)
def membrane_pull(r: float, L_f: float, angle: float, cos_angle: float, dp: float, noise: float) -> float:
    """Eq. (9) with |dp| (noise-corrected) for one membrane at one point, given cos(angle) [N]; 0 when
    no pressure difference acts on it (``dp`` = 0 and no noise), whatever the angle."""
    if dp == 0.0 and not noise > 0.0:
        return 0.0
    return np.pi * r * L_f * (cos_angle / angle) * noise_abs(dp, noise)


@jit(inline=True)
def plate_pressure(p_c: float, p_i: float, p_e: float, r_e: float, r_i: float, r_c: float) -> float:
    """Eq. (10) at one point [N]."""
    return np.pi * (r_c**2 * p_c + (r_i**2 - r_c**2) * p_i + (r_e**2 - r_i**2) * p_e)


@jit(inline=True)
def elastic(L: float, L_f: float, k: float, c_m: float) -> float:
    """Eq. (18) at one point [N]."""
    return k * (L - L_f + c_m)


@jit(inline=True)
def point_in_domain(L: float, L_f: float, p_c: float, p_i: float, p_e: float) -> bool:
    """What :func:`operating_points` accepts, at one point, compiled: 0 < L <= L_f and each pressure finite
    and above -1 atm (a NaN fails every comparison)."""
    return (0.0 < L <= L_f and -P_ATM < p_c < math.inf and -P_ATM < p_i < math.inf and -P_ATM < p_e < math.inf)


INVALID_POINT, STRAIGHT_EXTERNAL, STRAIGHT_CENTRAL = 1, 2, 4
"""Status bits of the fused kernel: an input outside what :func:`operating_points` accepts (not finite,
p <= -1 atm, L outside (0, L_f]); a loaded membrane at phi + c <= 0 (the straight-fibre singularity)."""


@jit(inline=True)
def _identified_point(L, p_c, p_i, p_e, dp_c, sig_c, dp_e, sig_e, r_e, r_i, r_c, L_fe, L_fc, k, c_m,
                      c_e, cos_c_e, sin_c_e, c_c, cos_c_c, sin_c_c, same_fibres):
    """Eq. (21) at one operating point: (F [N], status bits). cos(phi + c) by the angle sum, with
    cos c and sin c given (computed once per design)."""
    phi_e, sin_e, cos_e = phi_sin_cos(L / L_fe)
    if same_fibres or L_fc == L_fe:
        phi_c, sin_c, cos_c = phi_e, sin_e, cos_e
    else:
        phi_c, sin_c, cos_c = phi_sin_cos(L / L_fc)
    angle_e, angle_c = phi_e + c_e, phi_c + c_c
    F = (membrane_pull(r_e, L_fe, angle_e, cos_e * cos_c_e - sin_e * sin_c_e, dp_e, sig_e)
         + membrane_pull(r_c, L_fc, angle_c, cos_c * cos_c_c - sin_c * sin_c_c, dp_c, sig_c)
         - plate_pressure(p_c, p_i, p_e, r_e, r_i, r_c))
    L_f = min(L_fe, L_fc)
    if k != 0.0:
        F += elastic(L, L_f, k, c_m)
    valid = point_in_domain(L, L_f, p_c, p_i, p_e)
    straight_e = ((dp_e != 0.0) | (sig_e > 0.0)) & (angle_e <= 0.0)
    straight_c = ((dp_c != 0.0) | (sig_c > 0.0)) & (angle_c <= 0.0)
    return F, (INVALID_POINT if not valid else 0) | (STRAIGHT_EXTERNAL if straight_e else 0) | (
        STRAIGHT_CENTRAL if straight_c else 0)


@jit
def _identified_map(L, p_c, p_i, p_e, dp_c, sig_c, dp_e, sig_e, r_e, r_i, r_c, L_fe, L_fc, k, c_m, c_e, c_c,
                    full, differences, out) -> int:
    """Eq. (21) over ``out.shape[0]`` points into ``out``; returns the union of the points' status bits.

    Every input is a 1-D column: bit i of ``full`` set, one value per point; else one value for all
    (columns in the order of the arguments). ``differences``: the membranes' pressure differences
    and noises are the columns dp_c, sig_c, dp_e, sig_e; else p_i - p_c and p_e, without noise."""
    n = out.shape[0]
    status = 0
    if n == 0:
        return status
    if full < 256 and not differences:  # one design: its constants once, and the points' loop vectorised
        ge, gi, gc, fe, fc, kk, cm, ce, cc = r_e[0], r_i[0], r_c[0], L_fe[0], L_fc[0], k[0], c_m[0], c_e[0], c_c[0]
        sin_ce, cos_ce = sin_cos(ce)
        sin_cc, cos_cc = sin_cos(cc)
        if full & 15 == 15 and fe == fc:
            for j in range(n):
                out[j], st = _identified_point(L[j], p_c[j], p_i[j], p_e[j], p_i[j] - p_c[j], 0.0, p_e[j], 0.0,
                                               ge, gi, gc, fe, fc, kk, cm, ce, cos_ce, sin_ce, cc, cos_cc, sin_cc,
                                               True)
                status |= st
            return status
        if full & 15 == 15:
            for j in range(n):
                out[j], st = _identified_point(L[j], p_c[j], p_i[j], p_e[j], p_i[j] - p_c[j], 0.0, p_e[j], 0.0,
                                               ge, gi, gc, fe, fc, kk, cm, ce, cos_ce, sin_ce, cc, cos_cc, sin_cc,
                                               False)
                status |= st
            return status
    s0, s1, s2, s3 = full & 1, (full >> 1) & 1, (full >> 2) & 1, (full >> 3) & 1
    s4, s5, s6, s7 = (full >> 4) & 1, (full >> 5) & 1, (full >> 6) & 1, (full >> 7) & 1
    s8, s9, s10, s11, s12 = (full >> 8) & 1, (full >> 9) & 1, (full >> 10) & 1, (full >> 11) & 1, (full >> 12) & 1
    s13, s14, s15, s16 = (full >> 13) & 1, (full >> 14) & 1, (full >> 15) & 1, (full >> 16) & 1
    last_ce, last_cc = c_e[0], c_c[0]
    sin_ce, cos_ce = sin_cos(last_ce)
    sin_cc, cos_cc = sin_cos(last_cc)
    for j in range(n):
        ce, cc = c_e[j * s15], c_c[j * s16]
        if ce != last_ce:  # a batch of parameters: their sines and cosines when they change
            last_ce = ce
            sin_ce, cos_ce = sin_cos(ce)
        if cc != last_cc:
            last_cc = cc
            sin_cc, cos_cc = sin_cos(cc)
        x, pc, pi, pe = L[j * s0], p_c[j * s1], p_i[j * s2], p_e[j * s3]
        if differences:
            dpc, sc, dpe, se = dp_c[j * s4], sig_c[j * s5], dp_e[j * s6], sig_e[j * s7]
        else:
            dpc, sc, dpe, se = pi - pc, 0.0, pe, 0.0
        out[j], st = _identified_point(x, pc, pi, pe, dpc, sc, dpe, se, r_e[j * s8], r_i[j * s9], r_c[j * s10],
                                       L_fe[j * s11], L_fc[j * s12], k[j * s13], c_m[j * s14], ce, cos_ce, sin_ce,
                                       cc, cos_cc, sin_cc, False)
        status |= st
    return status


@jit
def _identified_scalar(L, p_c, p_i, p_e, design) -> tuple[float, int]:
    """Eq. (21) at one operating point of one design (its nine inputs in the order of _DESIGN_FIELDS):
    (F [N], status bits), as :func:`_identified_map` computes it for that point."""
    r_e, r_i, r_c, L_fe, L_fc, k, c_m, c_e, c_c = (design[0], design[1], design[2], design[3], design[4],
                                                   design[5], design[6], design[7], design[8])
    sin_ce, cos_ce = sin_cos(c_e)
    sin_cc, cos_cc = sin_cos(c_c)
    return _identified_point(L, p_c, p_i, p_e, p_i - p_c, 0.0, p_e, 0.0, r_e, r_i, r_c, L_fe, L_fc, k, c_m,
                             c_e, cos_ce, sin_ce, c_c, cos_cc, sin_cc, False)


_DESIGN_FIELDS = ("r_e", "r_i", "r_c", "L_fe", "L_fc", "k", "c_m", "c_e", "c_c")
_SCALAR_TYPES = frozenset((float, int, np.float64))
"""Inputs of the one-point path of :func:`_points_force` (bool, a subclass of int, is not among them)."""


@lru_cache(maxsize=64)
def _one_design_vector(geometry: Geometry | SimplifiedGeometry, params: IdentifiedParameters) -> np.ndarray:
    """The nine inputs of one design in the order of _DESIGN_FIELDS (read-only: it is cached)."""
    vector = np.array([float(getattr(geometry if f in _DESIGN_FIELDS[:5] else params, f)) for f in _DESIGN_FIELDS])
    vector.flags.writeable = False
    return vector


@lru_cache(maxsize=64)
def _one_design_columns(geometry: Geometry | SimplifiedGeometry, params: IdentifiedParameters) -> tuple:
    """The same as one-value columns of the fused kernel (writable, as it takes them)."""
    return tuple(np.array([v]) for v in _one_design_vector(geometry, params))


def _design_columns(geometry, params) -> tuple[tuple, tuple[int, ...] | None]:
    """The nine design inputs of eq. (21) as float arrays, and their broadcast shape (None: one design, its
    cached one-value columns)."""
    if type(geometry) in (Geometry, SimplifiedGeometry) and type(params) is IdentifiedParameters:
        return _one_design_columns(geometry, params), None
    for name, value, fields, kinds in (("geometry", geometry, _DESIGN_FIELDS[:5], "a Geometry, SimplifiedGeometry or "
                                        "GeometryBatch"), ("params", params, _DESIGN_FIELDS[5:],
                                                           "IdentifiedParameters or a ParameterBatch")):
        if not all(hasattr(value, f) for f in fields):
            raise InvalidInputError(name, f"must be {kinds}; got {type(value).__name__}")
    arrays = tuple(np.asarray(getattr(geometry if f in _DESIGN_FIELDS[:5] else params, f), dtype=float)
                   for f in _DESIGN_FIELDS)
    return arrays, np.broadcast_shapes(*(a.shape for a in arrays))


def _columns(arrays, shape) -> tuple[list, int]:
    """Each array as a 1-D column of the fused kernel (one value, or one per point of ``shape``), and the
    bit mask of the columns with one value per point."""
    one = math.prod(shape) == 1
    out, full = [], 0
    for i, a in enumerate(arrays):
        if a.size == 1:
            column = a.reshape(1)
            out.append(column if column.flags.writeable else column.copy())
            if one:
                full |= 1 << i
        else:
            out.append(contiguous_column(a, shape))
            full |= 1 << i
    return out, full


_NO_DIFFERENCE_COLUMNS = [np.zeros(1) for _ in range(4)]
THREADED_POINTS = 1 << 16
"""From this many points on, the fused kernel shares them among the batch replay's threads."""


def _evaluate(points, geometry, params, differences=None) -> tuple[np.ndarray, int]:
    """Eq. (21) at the four point arrays (L, p_c, p_i, p_e) by the fused kernel: (F, status bits)."""
    require_phi_table()
    design, design_shape = _design_columns(geometry, params)
    extra = () if differences is None else tuple(np.asarray(v, dtype=float) for v in differences)
    shapes = {a.shape for a in (*points, *extra)} | {design_shape or ()}
    shapes.discard(())  # one-value inputs broadcast to any shape
    shape = (shapes.pop() if shapes else ()) if len(shapes) <= 1 else np.broadcast_shapes(*shapes)
    columns, full = _columns((*points, *extra), shape)
    if differences is None:  # the kernel's unused difference columns: one zero each, made once
        columns += _NO_DIFFERENCE_COLUMNS
        full |= (15 << 4) if math.prod(shape) == 1 else 0
    if design_shape is not None:
        design, wide = _columns(design, shape)
        full |= wide << len(columns)
    columns += design  # one design: its cached one-value columns as they are
    out = np.empty(shape)
    flat = out.reshape(-1)
    if flat.size < THREADED_POINTS:
        return out, _identified_map(*columns, full, differences is not None, flat)
    statuses = np.zeros(threads.THREADS, dtype=np.int64)
    index = np.arange(threads.THREADS)
    cuts = np.linspace(0, flat.size, threads.THREADS + 1).round().astype(int)
    wide = [i for i in range(len(columns)) if full >> i & 1]

    def run(chunk, _):
        lo, hi = cuts[chunk[0]], cuts[chunk[0] + 1]
        part = [c[lo:hi] if i in wide else c for i, c in enumerate(columns)]
        statuses[chunk[0]] = _identified_map(*part, full, differences is not None, flat[lo:hi])

    threads.in_threads(run, [index, statuses])
    return out, int(np.bitwise_or.reduce(statuses))


def _raise_if_straight(straight: np.ndarray, membrane: str, correction: float = 0.0) -> None:
    if straight.any() and correction < 0:  # the identified model, whose negative correction straightens the fibres
        raise ModelDomainError(
            "L",
            f"makes phi + c <= 0 for the {membrane} membrane{first_index(straight)}: its connection-angle correction "
            f"c = {correction:.4g} rad (< 0) straightens the fibres before L = L_f, and eq. (21) gives an unbounded "
            "force there; use a shorter L (the force grows without bound as phi + c -> 0) or a correction >= 0",
        )
    if straight.any():
        raise ModelDomainError(
            "L",
            f"reaches the straight-fibre singularity of the {membrane} membrane{first_index(straight)} "
            "(phi = 0 at L = L_f with a pressure difference across it): the simplified and ideal "
            "models give an unbounded force there; use L < L_f or the identified model",
        )


def _raise_for_status(status: int, op: OperatingPoints, geometry, params, differences) -> None:
    """The error of the first failing check, as the checks come in the numpy formulation (the external
    membrane's singularity before the central one's), from the status bits of the fused kernel."""
    _, _, ang_e, ang_c = _membrane_angles(op.L, geometry, params.c_e, params.c_c)
    (dp_c, sig_c), (dp_e, sig_e) = differences
    for bit, angle, dp, noise, name, c in ((STRAIGHT_EXTERNAL, ang_e, dp_e, sig_e, "external", params.c_e),
                                           (STRAIGHT_CENTRAL, ang_c, dp_c, sig_c, "central", params.c_c)):
        if status & bit:
            straight = ((np.asarray(dp) != 0) | (np.asarray(noise) > 0)) & (angle <= 0)
            c_there = np.broadcast_to(np.asarray(c, dtype=float), straight.shape)[straight]  # at the straight points
            _raise_if_straight(straight, name, float(c_there[0]) if c_there.size else 0.0)
    raise RuntimeError(f"the fused force kernel reported status {status} that the checks do not find")


def membrane_axial_force(r: float, L_f: float, angle, dp, *, membrane: str, noise: float = 0.0) -> np.ndarray:
    """Axial pull of one fibre membrane, eq. (9) with |dp| (see module notes) [N].

    Parameters
    ----------
    r : connection radius [m].  L_f : fibre length [m].
    angle : membrane angle phi (ideal) or phi + c (identified) [rad].
    dp : pressure difference across the membrane [Pa].
    """
    _raise_if_straight(((dp != 0) | (noise > 0)) & (angle <= 0), membrane)
    return elementwise(_membrane_pull_into, r, L_f, angle, dp, noise)


@jit
def _membrane_pull_into(r, L_f, angle, dp, noise, out) -> None:
    for j in range(out.shape[0]):
        out[j] = membrane_pull(r[j], L_f[j], angle[j], sin_cos(angle[j])[1], dp[j], noise[j])


@jit
def _plate_pressure_into(p_c, p_i, p_e, r_e, r_i, r_c, out) -> None:
    for j in range(out.shape[0]):
        out[j] = plate_pressure(p_c[j], p_i[j], p_e[j], r_e[j], r_i[j], r_c[j])


@jit
def _elastic_into(L, L_f, k, c_m, out) -> None:
    for j in range(out.shape[0]):
        out[j] = elastic(L[j], L_f[j], k[j], c_m[j])


@jit
def _noise_abs_into(x, sigma, out) -> None:
    for j in range(out.shape[0]):
        out[j] = noise_abs(x[j], sigma[j])


def plate_pressure_force(p_c, p_i, p_e, geometry: AnyGeometry) -> np.ndarray:
    """Pressure resultant on the end plate F_p, eq. (10) [N]."""
    g = geometry
    return elementwise(_plate_pressure_into, p_c, p_i, p_e, g.r_e, g.r_i, g.r_c)


def noise_corrected_abs(x, sigma) -> np.ndarray:
    """|x| corrected for zero-mean Gaussian noise of standard deviation ``sigma`` on x.

    |x| - sqrt(2/pi) sqrt(2) sigma exp(-x^2 / (2 sigma^2)): for x = 0 + noise its mean is 0 (|x| alone
    would average 0.80 sigma), and it equals |x| to 1e-4 sigma beyond 4.3 sigma. Used only when the
    pressures are noisy measurements (fitting), so that a membrane whose true pressure difference is
    zero (an exhausted chamber, two chambers at the same regulated pressure) is not credited with a
    spurious pull. ``sigma`` may be one per sample.
    """
    return elementwise(_noise_abs_into, x, sigma)


def simplified_force(L, p_c, p_i, p_e, geometry: SimplifiedGeometry) -> np.ndarray:
    """Actuator force of the simplified model, eq. (12) [N].

    F = pi r L_f cos(phi)/phi (|p_e| + |p_i - p_c|) - pi r^2 p_c, with phi(L) from eq. (7).
    In the paper's modes (p_i >= p_c, p_e >= 0) the bracket is (p_e + p_i - p_c) as printed.
    """
    op = operating_points(L, p_c, p_i, p_e, geometry)
    r, L_f = geometry.r, geometry.L_f
    phi = inverse_sinc(op.L / L_f)
    dp = np.abs(op.p_e) + np.abs(op.p_i - op.p_c)
    membranes = membrane_axial_force(r, L_f, phi, dp, membrane="central or external")
    return membranes - np.pi * r**2 * op.p_c


_ANGLES: dict = {}
_ANGLES_LOCK = threading.Lock()
ANGLE_CACHE_ENTRIES = 32
"""The membrane angles phi(L) of the last distinct plate-distance arrays (of up to ANGLE_CACHE_SIZE
samples) are kept: the stiffness, the pressure gradient and the effects evaluate them again and again
at the same L with other parameters."""
ANGLE_CACHE_SIZE = 200_000


def _membrane_angles(L: np.ndarray, geometry: AnyGeometry, c_e: float, c_c: float):
    phi_e, phi_c = fibre_angles(L, geometry)
    return phi_e, phi_c, phi_e + c_e, phi_c + c_c


def fibre_angles(L: np.ndarray, geometry: AnyGeometry):
    """phi_e, phi_c of eq. (7) at ``L`` (read-only arrays), remembered by the content of ``L``."""
    key = None
    if L.size <= ANGLE_CACHE_SIZE and np.ndim(geometry.L_fe) == 0 and np.ndim(geometry.L_fc) == 0:
        key = (L.shape, float(geometry.L_fe), float(geometry.L_fc),
               hashlib.blake2b(np.ascontiguousarray(L, dtype=float).tobytes(), digest_size=16).digest())
        with _ANGLES_LOCK:
            hit = _ANGLES.get(key)
        if hit is not None:
            return hit
    phi_e = inverse_sinc(L / geometry.L_fe)
    phi_c = phi_e if np.array_equal(geometry.L_fc, geometry.L_fe) else inverse_sinc(L / geometry.L_fc)
    if key is not None:
        phi_e.flags.writeable = False
        phi_c.flags.writeable = False
        with _ANGLES_LOCK:
            _ANGLES[key] = (phi_e, phi_c)
            while len(_ANGLES) > ANGLE_CACHE_ENTRIES:
                _ANGLES.pop(next(iter(_ANGLES)))
    return phi_e, phi_c


def membrane_differences(p_c, p_i, p_e, pressure_noise=(0.0, 0.0), neighbours=None):
    """The pressure differences across the central and external membranes (p_i - p_c, p_e) [Pa] and their
    noise, as eq. (9)'s |dp| takes them: measured ones at the mean of each sample's sweep neighbours
    (``neighbours``: a :class:`~bifac3_model.identification.dataset.SweepNeighbours`, in fits only; see there why), with
    the noise of that mean."""
    out = []
    for dp, sigma in ((np.asarray(p_i) - np.asarray(p_c), pressure_noise[0]), (np.asarray(p_e), pressure_noise[1])):
        if neighbours is not None and sigma > 0:
            dp, sigma = neighbours.mean_of_others(dp), neighbours.noise_of_mean(sigma)
        out.append((dp, sigma))
    return out


def _force(op: OperatingPoints, geometry: AnyGeometry, params: IdentifiedParameters,
           pressure_noise: tuple[float, float] = (0.0, 0.0), neighbours=None) -> np.ndarray:
    """Eq. (21) at operating points already checked (by :func:`operating_points`, or from a solver's
    state: not checked again, a non-finite state gives a non-finite force for the solver to see)."""
    points = (op.L, op.p_c, op.p_i, op.p_e)
    differences = None
    if neighbours is not None or any(pressure_noise):
        differences = membrane_differences(op.p_c, op.p_i, op.p_e, pressure_noise, neighbours)
    F, status = _evaluate(points, geometry, params, None if differences is None else
                          (differences[0][0], differences[0][1], differences[1][0], differences[1][1]))
    if status & ~INVALID_POINT:
        if differences is None:
            differences = membrane_differences(op.p_c, op.p_i, op.p_e)
        _raise_for_status(status & ~INVALID_POINT, op, geometry, params, differences)
    return F


def elastic_force(L, geometry: AnyGeometry, params: IdentifiedParameters) -> np.ndarray:
    """Resistance of the membranes to deformation, eq. (18): F_k = k (L - L_f + c_m) [N].

    L_f is the shorter fibre length (both are 85.6 mm on the prototype; the paper does not
    say which to use when they differ).
    """
    return elementwise(_elastic_into, L, geometry.L_f, params.k, params.c_m)


_NO_NOISE = (0.0, 0.0)


def _checked_noise(pressure_noise) -> tuple[float, float]:
    """``pressure_noise`` as two finite standard deviations >= 0 [Pa], or an error naming it."""
    try:
        values = tuple(pressure_noise)
    except TypeError:
        values = ()
    if len(values) != 2:
        raise InvalidInputError("pressure_noise", f"must be two standard deviations [Pa], of p_i - p_c and of p_e; "
                                                  f"got {pressure_noise!r}")
    sigmas = tuple(as_finite_float("pressure_noise", v) for v in values)
    if min(sigmas) < 0:
        raise InvalidInputError("pressure_noise", f"must be >= 0 (standard deviations); got {sigmas}")
    return sigmas


def _points_force(L, p_c, p_i, p_e, geometry: AnyGeometry, params, pressure_noise=(0.0, 0.0),
                  neighbours=None) -> np.ndarray:
    """Eq. (21) at unchecked inputs: the fused kernel checks them as it goes; a failed check is reported
    by the checks of :func:`operating_points` (same errors, same order)."""
    if not (type(pressure_noise) is tuple and pressure_noise == _NO_NOISE):
        pressure_noise = _checked_noise(pressure_noise)
    if neighbours is not None or any(pressure_noise):  # fits: the differences and their noise first
        return _force(operating_points(L, p_c, p_i, p_e, geometry), geometry, params, pressure_noise, neighbours)
    if (type(L) in _SCALAR_TYPES and type(p_c) in _SCALAR_TYPES and type(p_i) in _SCALAR_TYPES
            and type(p_e) in _SCALAR_TYPES and type(geometry) in (Geometry, SimplifiedGeometry)
            and type(params) is IdentifiedParameters):  # one point of one design: no arrays to make
        require_phi_table()
        try:
            F, status = _identified_scalar(float(L), float(p_c), float(p_i), float(p_e),
                                           _one_design_vector(geometry, params))
        except OverflowError:  # an int beyond float: the checks below say so
            status = INVALID_POINT
        if not status:
            return np.array(F)
    try:
        points = (as_float_array("L", L), as_float_array("p_c", p_c), as_float_array("p_i", p_i),
                  as_float_array("p_e", p_e))
        F, status = _evaluate(points, geometry, params)
    except InvalidInputError:  # a design that is not one
        raise
    except (TypeError, ValueError, OverflowError):  # not numbers (or an int beyond float), shapes that do not
        # broadcast: the checks say which
        operating_points(L, p_c, p_i, p_e, geometry)
        raise
    if status & INVALID_POINT:
        operating_points(L, p_c, p_i, p_e, geometry)
    if status:
        op = OperatingPoints(*np.broadcast_arrays(*points))
        _raise_for_status(status, op, geometry, params, membrane_differences(op.p_c, op.p_i, op.p_e))
    return F


def ideal_force(L, p_c, p_i, p_e, geometry: AnyGeometry) -> np.ndarray:
    """Actuator force of the ideal model, eq. (16) [N].

    Actual radii r_e, r_i, r_c and fibre lengths L_fe, L_fc; phi_e, phi_c from eq. (7) with
    each membrane's own fibre length. Valid for 0 < L < min(L_fe, L_fc); at L = L_f the
    membrane term is unbounded unless no pressure difference acts on that membrane.
    """
    return _points_force(L, p_c, p_i, p_e, geometry, NO_CORRECTION)


def identified_force(L, p_c, p_i, p_e, geometry: AnyGeometry, params: IdentifiedParameters, *,
                     pressure_noise: tuple[float, float] = (0.0, 0.0), neighbours=None) -> np.ndarray:
    """Actuator force of the identified model, eq. (21) [N].

    F = F_mea + F_mca - F_p + F_k with the corrected angles phi_ec = phi_e + c_e,
    phi_cc = phi_c + c_c (eqs. (19)-(20)) in eq. (9) and F_k from eq. (18). Finite on the whole
    domain 0 < L <= L_f when c_e, c_c > 0.

    ``pressure_noise`` = (sigma of p_i - p_c, sigma of p_e) [Pa]: for measured, noisy pressures,
    |dp| is replaced by :func:`noise_corrected_abs` (see there); 0 for the exact model.
    ``neighbours`` - in a fit to a measured series, |dp| at the mean over each sample's sweep
    neighbours (:func:`membrane_differences`).

    Evaluated in one compiled pass over the points (:func:`_identified_map`), with the checks of
    :func:`operating_points` made along the way.
    """
    return _points_force(L, p_c, p_i, p_e, geometry, params, pressure_noise, neighbours)
