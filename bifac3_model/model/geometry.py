"""Actuator geometry and the membrane angle phi(L) of eq. (7).

Hypotheses 1-2 of the paper: the central and external membranes are inextensible along
their fibres and take the shape of a circular arc of fixed length L_f and variable radius R
between the plates, eq. (6)::

    R * 2 phi = L_f,    R * sin(phi) = L / 2    =>    L / L_f = sin(phi) / phi    (7)

Notes
-----
On 0 < L/L_f <= 1 eq. (7) has exactly one root phi in [0, pi): phi = 0 at L = L_f (straight
fibres), phi = pi/2 at L/L_f = 2/pi (half circle), phi -> pi as L -> 0. L > L_f would need
the fibres to stretch and is outside every model: it raises :class:`ModelDomainError`.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from .._kernels.jit import jit
from ..errors import GeometryError, ModelDomainError, as_finite_array, as_positive, first_index

TWO_OVER_PI = 2.0 / np.pi
"""L/L_f at which the arc is a half circle (phi = pi/2): tensile terms change sign below it."""


@dataclass(frozen=True)
class Geometry:
    """Constructive geometry of a BiFAC3 actuator (ideal and identified models).

    Parameters
    ----------
    r_e, r_i, r_c : float
        Connection radii of the external, intermediate and central membranes to the end
        plates [m]; a buildable actuator has 0 < r_c < r_i < r_e.
    L_fe, L_fc : float
        Fibre lengths of the external and central membranes in an axial section [m].
    """

    r_e: float
    r_i: float
    r_c: float
    L_fe: float
    L_fc: float

    def __post_init__(self) -> None:
        for name in ("r_e", "r_i", "r_c", "L_fe", "L_fc"):
            try:
                value = as_positive(name, getattr(self, name))
            except ValueError as exc:
                raise GeometryError(name, exc.args[0].split("` ", 1)[1]) from None
            object.__setattr__(self, name, value)
        if not self.r_c < self.r_i:
            raise GeometryError(
                "r_c",
                f"({self.r_c!r} m) must be smaller than `r_i` ({self.r_i!r} m): the central "
                "membrane lies inside the intermediate one",
            )
        if not self.r_i < self.r_e:
            raise GeometryError(
                "r_i",
                f"({self.r_i!r} m) must be smaller than `r_e` ({self.r_e!r} m): the "
                "intermediate membrane lies inside the external one",
            )

    @property
    def L_f(self) -> float:
        """Longest admissible plate distance [m]: the shorter fibre length."""
        return min(self.L_fe, self.L_fc)

    @property
    def delta(self) -> float:
        """Slimness ratio delta = L_fc / r_e [-] (section 6: 1.3 for the prototype)."""
        return self.L_fc / self.r_e

    @property
    def area(self) -> float:
        """End-plate area A = pi r_e^2 [m^2], the reference of the dimensionless forces."""
        return np.pi * self.r_e**2

    def as_dict(self) -> dict[str, float]:
        return {n: getattr(self, n) for n in ("r_e", "r_i", "r_c", "L_fe", "L_fc")}


@dataclass(frozen=True)
class SimplifiedGeometry:
    """Geometry of the simplified model (section 4): all radii r, all fibres L_f.

    Exposes the same attributes as :class:`Geometry` (r_e = r_i = r_c = r, L_fe = L_fc = L_f)
    so that the ideal model can be evaluated on it (eq. (16) then reduces to eq. (12)).
    """

    r: float
    L_f: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "r", _positive_geometry("r", self.r))
        object.__setattr__(self, "L_f", _positive_geometry("L_f", self.L_f))

    r_e = property(lambda self: self.r)
    r_i = property(lambda self: self.r)
    r_c = property(lambda self: self.r)
    L_fe = property(lambda self: self.L_f)
    L_fc = property(lambda self: self.L_f)

    @property
    def delta(self) -> float:
        """Slimness ratio delta = L_f / r [-]."""
        return self.L_f / self.r

    @property
    def area(self) -> float:
        """End-plate area A = pi r^2 [m^2]."""
        return np.pi * self.r**2


@dataclass(frozen=True)
class GeometryBatch:
    """Many geometries at once, for the vectorised models: each radius and fibre length an array
    (broadcast together) [m], with the same rules as :class:`Geometry` elementwise (positive,
    r_c < r_i < r_e). The force functions accept it wherever they accept a :class:`Geometry`: the
    operating points broadcast against its arrays."""

    r_e: np.ndarray
    r_i: np.ndarray
    r_c: np.ndarray
    L_fe: np.ndarray
    L_fc: np.ndarray

    def __post_init__(self) -> None:
        names = ("r_e", "r_i", "r_c", "L_fe", "L_fc")
        arrays = np.broadcast_arrays(*(as_finite_array(n, getattr(self, n)) for n in names))
        for name, value in zip(names, arrays, strict=True):
            if (value <= 0).any():
                raise GeometryError(name, f"must be positive; got {float(value[value <= 0].flat[0])!r} m")
            object.__setattr__(self, name, value)
        for inner, outer in (("r_c", "r_i"), ("r_i", "r_e")):
            bad = getattr(self, inner) >= getattr(self, outer)
            if bad.any():
                raise GeometryError(inner, f"must be smaller than `{outer}`{first_index(bad)}")

    @property
    def L_f(self) -> np.ndarray:
        """The shorter fibre length of each geometry [m]."""
        return np.minimum(self.L_fe, self.L_fc)

    @property
    def area(self) -> np.ndarray:
        """End-plate area pi r_e^2 of each geometry [m^2]."""
        return np.pi * self.r_e**2


def _positive_geometry(name: str, value) -> float:
    try:
        return as_positive(name, value)
    except ValueError as exc:
        raise GeometryError(name, exc.args[0].split("` ", 1)[1]) from None


@dataclass(frozen=True)
class Stack:
    """``n`` identical actuators connected in series through the threaded heads (section 6).

    Every unit carries the same force; lengths, strokes and volumes add, stiffnesses
    combine in series (k_stack = k_unit / n).
    """

    geometry: Geometry | SimplifiedGeometry
    n: int

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int | np.integer) or self.n < 1:
            raise GeometryError("n", f"must be a whole number of actuators >= 1; got {self.n!r}")

    def unit_length(self, L_stack) -> np.ndarray:
        """Plate distance of each unit [m] for a stack length ``L_stack`` [m]."""
        return as_finite_array("L_stack", L_stack) / self.n

    def stack_length(self, L_unit) -> np.ndarray:
        """Stack length [m] for a unit plate distance ``L_unit`` [m]."""
        return as_finite_array("L_unit", L_unit) * self.n

    def stack_stiffness(self, k_unit) -> np.ndarray:
        """Axial stiffness of the stack [N/m] from that of one unit [N/m]."""
        return as_finite_array("k_unit", k_unit) / self.n


# --- phi(L): inverse of sin(phi)/phi on (0, 1] --------------------------------------------
#
# Written once, as compiled functions of scalars (numba, see :mod:`bifac3_model._kernels.jit`): the fused force kernel
# of :mod:`.forces` inlines them, and the numpy-facing functions below run the same code over arrays.

_SERIES_PHI = 0.5  # below this angle 1 - sin(phi)/phi is summed as a series (no cancellation)
_SLOPE_SERIES_PHI = 0.1  # below this angle sinc'(phi) is summed as a series


def _factorial(n: int) -> float:
    out = 1.0
    for k in range(2, n + 1):
        out *= k
    return out


# sum_{n>=1} (-1)^(n+1) phi^(2n) / (2n+1)!, 9 terms (< 1e-22 at phi = 0.5), innermost first
_ONE_MINUS_SINC_TERMS = tuple((-1) ** (n + 1) / _factorial(2 * n + 1) for n in range(9, 0, -1))

# sin and cos by the kernels of fdlibm (Sun Microsystems, freely distributable), |error| < 1 ulp on
# |r| <= pi/4, after a Cody-Waite reduction by pi/2. Written out rather than taken from libm so
# that a loop calling them stays free of calls and LLVM vectorises it.
_SIN_TERMS = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
              2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS_TERMS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
              -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_TWO_OVER_PI_DOUBLE = 6.36619772367581382433e-01
_PI_OVER_2_HEAD = 1.57079632673412561417e+00  # first 33 bits of pi/2: k * head is exact for |k| < 2^20
_PI_OVER_2_TAIL = 6.07710050650619224932e-11  # pi/2 - head
SIN_COS_RANGE = 1e5
"""|x| up to which :func:`sin_cos` reduces its argument itself [rad] (beyond it: libm)."""


@jit(inline=True)
def _sin_cos_reduced(x: float):
    """(sin x, cos x) for |x| <= SIN_COS_RANGE, within an ulp."""
    quarter_turns = math.floor(x * _TWO_OVER_PI_DOUBLE + 0.5)
    r = (x - quarter_turns * _PI_OVER_2_HEAD) - quarter_turns * _PI_OVER_2_TAIL
    z = r * r
    s1, s2, s3, s4, s5, s6 = _SIN_TERMS
    c1, c2, c3, c4, c5, c6 = _COS_TERMS
    sin_r = r + r * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
    tail = z * z * (c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6)))))
    half_z = 0.5 * z
    w = 1.0 - half_z
    cos_r = w + (((1.0 - w) - half_z) + tail)
    q = quarter_turns - 4.0 * math.floor(quarter_turns * 0.25)  # quadrant 0..3
    sin_x = sin_r if q == 0.0 else (cos_r if q == 1.0 else (-sin_r if q == 2.0 else -cos_r))
    cos_x = cos_r if q == 0.0 else (-sin_r if q == 1.0 else (-cos_r if q == 2.0 else sin_r))
    return sin_x, cos_x


@jit(inline=True)
def sin_cos(x: float):
    """(sin x, cos x) [-], compiled; see :func:`_sin_cos_reduced`."""
    if abs(x) > SIN_COS_RANGE:
        return math.sin(x), math.cos(x)
    return _sin_cos_reduced(x)


@jit(inline=True)
def _one_minus_sinc_series(phi: float) -> float:
    p2 = phi * phi
    series = 0.0
    for term in _ONE_MINUS_SINC_TERMS:
        series = p2 * (term + series)
    return series


@jit(inline=True)
def _one_minus_sinc_of(phi: float, sin_phi: float) -> float:
    if abs(phi) < _SERIES_PHI:
        return _one_minus_sinc_series(phi)
    return 1.0 - sin_phi / phi


@jit(inline=True)
def _sinc_slope_series(phi: float) -> float:
    p2 = phi * phi
    return -phi * (1 / 3 - p2 * (1 / 30 - p2 * (1 / 840 - p2 / 45360)))


@jit(inline=True)
def _sinc_slope_of(phi: float, sin_phi: float, cos_phi: float) -> float:
    if abs(phi) < _SLOPE_SERIES_PHI:
        return _sinc_slope_series(phi)
    return (phi * cos_phi - sin_phi) / (phi * phi)


@jit(inline=True)
def _one_minus_sinc_scalar(phi: float) -> float:
    return _one_minus_sinc_of(phi, sin_cos(phi)[0])


@jit(inline=True)
def _sinc_derivative_scalar(phi: float) -> float:
    sin_phi, cos_phi = sin_cos(phi)
    return _sinc_slope_of(phi, sin_phi, cos_phi)


@jit
def _one_minus_sinc_into(phi, out) -> None:
    for j in range(phi.shape[0]):
        out[j] = _one_minus_sinc_scalar(phi[j])


@jit
def _sinc_derivative_into(phi, out) -> None:
    for j in range(phi.shape[0]):
        out[j] = _sinc_derivative_scalar(phi[j])


def elementwise(kernel, *values) -> np.ndarray:
    """``kernel(*columns, out)`` of a compiled loop over the elements of ``values`` broadcast together
    (each as a contiguous 1-D float array), into a new array of their broadcast shape."""
    arrays = [np.asarray(v, dtype=float) for v in values]
    out = np.empty(np.broadcast_shapes(*(a.shape for a in arrays)))
    kernel(*(contiguous_column(a, out.shape) for a in arrays), out.reshape(-1))
    return out


def contiguous_column(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``shape``, as a writable C-contiguous 1-D array: a view of ``a`` when it is one
    (compiled functions are compiled again for read-only arrays)."""
    if a.shape == shape and a.flags.c_contiguous:
        view = a.reshape(-1)  # a new view: without the write warning of np.broadcast_arrays' results
        if view.flags.writeable:
            return view
    column = np.empty(shape)
    column[...] = a
    return column.reshape(-1)


def one_minus_sinc(phi) -> np.ndarray:
    """1 - sin(phi)/phi, accurate to rounding also for small phi [-]."""
    return elementwise(_one_minus_sinc_into, phi)


def sinc_derivative(phi) -> np.ndarray:
    """d/dphi [sin(phi)/phi] = (phi cos(phi) - sin(phi)) / phi^2 [1/rad]."""
    return elementwise(_sinc_derivative_into, phi)


PHI_TABLE_NODES = 1025
_PHI_H = 1.0 / (PHI_TABLE_NODES - 1)  # a power of 2: the nodes j * h are exact


@jit(allocates=True)
def _build_phi_table(n_nodes: int):
    """phi and dphi/ds on a grid of s = sqrt(1 - L/L_f) in [0, 1], by bisection.

    phi is a smooth function of s on the whole closed interval (phi ~ sqrt(6) s near s = 0,
    phi ~ pi (1 - x) near x = 0), so cubic Hermite interpolation in s starts within ~1e-12 rad
    of the root everywhere and one Newton step reaches machine precision.
    """
    phi = np.empty(n_nodes)
    dphi_ds = np.empty(n_nodes)
    h = 1.0 / (n_nodes - 1)
    for j in range(n_nodes):
        s = j * h
        x = 1.0 - s * s
        lo, hi = 0.0, np.pi
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            if 1.0 - _one_minus_sinc_scalar(mid) < x:  # sinc decreases: the root is left of mid
                hi = mid
            else:
                lo = mid
        phi[j] = 0.5 * (lo + hi)
    phi[0], phi[n_nodes - 1] = 0.0, np.pi
    for j in range(1, n_nodes):
        dphi_ds[j] = -2.0 * (j * h) / _sinc_derivative_scalar(phi[j])  # dx/ds = -2 s, dphi/dx = 1 / sinc'
    dphi_ds[0] = np.sqrt(6.0)  # phi ~ sqrt(6 (1 - x)) = sqrt(6) s
    return phi, dphi_ds


# Built at the first use (compiling or loading compiled code takes time that an import should not);
# the compiled functions below read them as constants, so they exist before any of those is compiled.
_PHI_TABLE = _DPHI_TABLE = None
_PHI_TABLE_LOCK = threading.Lock()


def require_phi_table() -> None:
    """Build the table of phi(s) that :func:`phi_sin_cos` reads, once per process. Every Python
    function that calls compiled code using eq. (7) calls this first."""
    global _PHI_TABLE, _DPHI_TABLE
    if _DPHI_TABLE is None:
        with _PHI_TABLE_LOCK:
            if _DPHI_TABLE is None:
                phi, dphi = _build_phi_table(PHI_TABLE_NODES)
                phi.flags.writeable = dphi.flags.writeable = False
                _PHI_TABLE = phi
                _DPHI_TABLE = dphi


@jit(inline=True)
def phi_sin_cos(x: float):
    """(phi, sin phi, cos phi) with phi in [0, pi) the root of sin(phi)/phi = x for x in (0, 1],
    compiled (see :func:`inverse_sinc`; NaN for NaN). ``require_phi_table()`` first."""
    u = 1.0 - x
    s = math.sqrt(u if u > 0.0 else 0.0)
    # cubic Hermite interpolation of the tabulated phi(s)
    pos = s / _PHI_H
    i = int(pos if pos <= PHI_TABLE_NODES - 2.0 else PHI_TABLE_NODES - 2.0)
    t = pos - i
    t2 = t * t
    t3 = t2 * t
    h01 = 3.0 * t2 - 2.0 * t3
    h11 = t3 - t2
    phi = (_PHI_TABLE[i] * (1.0 - h01) + _PHI_TABLE[i + 1] * h01
           + _PHI_H * (_DPHI_TABLE[i] * (t - 2.0 * t2 + t3) + _DPHI_TABLE[i + 1] * h11))
    # one Newton step on r(phi) = x - sin(phi)/phi; below _SERIES_PHI as (1 - sinc(phi)) - (1 - x)
    sin_phi, cos_phi = _sin_cos_reduced(phi)
    slope = (sin_phi - phi * cos_phi) / (phi * phi)  # -sinc'(phi), exactly -_sinc_slope_of's direct form
    if phi < _SERIES_PHI:
        residual = _one_minus_sinc_series(phi) - u
        if phi < _SLOPE_SERIES_PHI:
            slope = -_sinc_slope_series(phi)
    else:
        residual = x - sin_phi / phi
    step = residual / slope if slope > 0.0 else 0.0
    if x >= 1.0:
        return 0.0, 0.0, 1.0
    if not x < 1.0:  # NaN
        return x, x, x
    # sin and cos of phi - step to first order in step (|step| < 1e-11: the next term is below rounding)
    return phi - step, sin_phi - step * cos_phi, cos_phi + step * sin_phi


@jit
def _inverse_sinc_into(x, out) -> None:
    for j in range(x.shape[0]):
        out[j] = phi_sin_cos(x[j])[0]


def inverse_sinc(x) -> np.ndarray:
    """Root phi in [0, pi) of sin(phi)/phi = x for x in (0, 1] [rad], vectorised.

    A cubic Hermite table in s = sqrt(1 - x) gives the start, one Newton step on
    r(phi) = x - sin(phi)/phi finishes it. For phi < 1/2 the residual is evaluated as
    (1 - sinc(phi)) - (1 - x), with 1 - x exact and 1 - sinc summed as a series, so that
    phi keeps full relative precision as x -> 1 (relative to x as given: the rounding of a ratio
    x = L/L_f within a few ulps of 1 moves phi by up to ~20 %, see docs/model.md). Accuracy:
    |sin(phi)/phi - x| <= 1e-14 x for x >= 0.02, and within 2.3e-16 absolute for every x (below x = 0.02 the spacing of
    doubles near pi is the limit). ``x = 1`` gives exactly 0. Compiled (:func:`phi_sin_cos`).
    """
    require_phi_table()
    return elementwise(_inverse_sinc_into, x)


def phi_of_length(L, L_f: float, *, argument: str = "L") -> np.ndarray:
    """Membrane angle phi(L) of eq. (7) [rad] for plate distance ``L`` [m].

    Parameters
    ----------
    L : array_like
        Plate distance [m]; must satisfy 0 < L <= L_f.
    L_f : float
        Fibre length of the membrane [m].

    Raises
    ------
    ModelDomainError
        If L <= 0 or L > L_f (the fibres would have to stretch).
    """
    L = as_finite_array(argument, L)
    _check_length_domain(L, L_f, argument)
    return inverse_sinc(L / L_f)


def _check_length_domain(L: np.ndarray, L_f: float, argument: str) -> None:
    if (L <= 0).any():
        bad = L <= 0
        raise ModelDomainError(
            argument, f"must be a positive plate distance; got {float(L[bad].flat[0])!r} m{first_index(bad)}"
        )
    if (L > L_f).any():
        L, L_f = np.broadcast_arrays(L, L_f)  # L_f is an array for a GeometryBatch
        bad = L > L_f
        raise ModelDomainError(
            argument,
            f"= {float(L[bad].flat[0])!r} m{first_index(bad)} exceeds the fibre length "
            f"L_f = {float(L_f[bad].flat[0])!r} m: "
            "inextensible fibres cannot be longer than straight (L <= L_f)",
        )


@jit(inline=True)
def arc_sag(phi: float, L_f: float) -> float:
    """:func:`membrane_sag` of one angle, compiled."""
    if phi < 1e-4:
        return L_f * phi / 4.0
    return L_f * (1.0 - math.cos(phi)) / (2.0 * phi)


@jit
def _arc_sag_into(phi, L_f, out) -> None:
    for j in range(out.shape[0]):
        out[j] = arc_sag(phi[j], L_f[j])


def membrane_sag(phi, L_f: float) -> np.ndarray:
    """Radial bulge (sagitta) of the circular-arc membrane, R (1 - cos phi) [m].

    With R = L_f / (2 phi), eq. (6); 0 at phi = 0 (L_f phi / 4 below phi = 1e-4, where the direct
    form loses its digits). Past phi = pi/2 the arc overhangs and its largest radial excursion is
    R (1 - cos phi) still, measured from the chord. Compiled (:func:`arc_sag`).
    """
    return elementwise(_arc_sag_into, phi, L_f)
