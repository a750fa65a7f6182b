"""Chamber volumes V_c(L), V_i(L), V_e(L) and their derivatives dV/dL.

The paper uses V(L) in eq. (5) without printing it; it follows from hypothesis 2 (circular
arc of fixed length L_f, radius R = L_f / (2 phi)) by revolving the arc about the axis.

Volume enclosed by one membrane
-------------------------------
For a membrane of connection radius r whose arc bulges by sigma = +1 (outwards) or
-1 (inwards), parametrise the arc by theta in [-phi, phi]: z = L/2 + R sin(theta),
rho = r + sigma R (cos(theta) - cos(phi)). The enclosed volume, by Green's theorem
V = integral of pi rho^2 dz (valid past phi = pi/2 too, where the arc overhangs), is::

    V = pi [ r^2 L + 2 sigma r R^2 K(phi) + R^3 J(phi) ]
    K(phi) = phi - sin(phi) cos(phi)                   (R^2 K: area of the circular segment)
    J(phi) = 3/2 sin(phi) + 1/6 sin(3 phi) - 2 phi cos(phi)

with K ~ 2/3 phi^3 and J ~ 4/15 phi^5 for small phi (summed as series there).

Chambers (paper's hypotheses: the central membrane keeps its design shape, bulging inwards
as in tension mode; the intermediate membrane is a rigid cylinder of radius r_i)::

    V_c = V(r_c, L_fc, sigma=-1)
    V_i = pi r_i^2 L - V_c
    V_e = V(r_e, L_fe, sigma=+1) - pi r_i^2 L

plus a constant dead volume per chamber (ports and passages in the heads). The bulge
directions do not follow the pressures: a reversal (p_c > p_i, p_e < 0) or a collapse of
the intermediate membrane (p_e > p_i) is reported as a validity warning, not modelled in
the volumes. dV/dL is unbounded as L -> L_f (the sagitta grows like sqrt(L_f - L)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, ModelDomainError, as_finite_array
from .geometry import Geometry, _check_length_domain, inverse_sinc, sinc_derivative

_SERIES = 0.35


def _series(phi: np.ndarray, coefficients: list[float], power0: int) -> np.ndarray:
    """sum_k coefficients[k] * phi^(power0 + 2k)."""
    p2 = phi * phi
    out = np.zeros_like(phi)
    for c in reversed(coefficients):
        out = out * p2 + c
    return out * phi**power0


def _odd_series_coefficients(term) -> list[float]:
    """Coefficients of phi^(2n+1), n = 0..11, from term(n)."""
    return [term(n) for n in range(12)]


def _fact(n: int) -> float:
    out = 1.0
    for k in range(2, n + 1):
        out *= k
    return out


# K(phi) = (x - sin x)/2 with x = 2 phi  ->  coefficient of phi^(2n+1): (-1)^(n+1) 2^(2n) / (2n+1)!
_K_COEF = _odd_series_coefficients(lambda n: 0.0 if n == 0 else (-1) ** (n + 1) * 2.0 ** (2 * n) / _fact(2 * n + 1))
# J(phi): coefficient of phi^(2n+1): (-1)^n [3/2 + 3^(2n)/2 - 2 (2n+1)] / (2n+1)!
_J_COEF = _odd_series_coefficients(lambda n: (-1) ** n * (1.5 + 0.5 * 9.0**n - 2 * (2 * n + 1)) / _fact(2 * n + 1))


def _k_over_phi2(phi: np.ndarray) -> np.ndarray:
    """K(phi) / phi^2."""
    small = phi < _SERIES
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = (phi - np.sin(phi) * np.cos(phi)) / phi**2
    return np.where(small, _series(phi, _K_COEF[1:], 1), direct)


def _j_over_phi3(phi: np.ndarray) -> np.ndarray:
    """J(phi) / phi^3."""
    small = phi < _SERIES
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = (1.5 * np.sin(phi) + np.sin(3 * phi) / 6 - 2 * phi * np.cos(phi)) / phi**3
    return np.where(small, _series(phi, _J_COEF[2:], 2), direct)


def _dk_over_phi2(phi: np.ndarray) -> np.ndarray:
    """d/dphi [K / phi^2] = 2 sin^2(phi)/phi^2 - 2 K/phi^3."""
    small = phi < _SERIES
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = 2 * np.sin(phi) ** 2 / phi**2 - 2 * (phi - np.sin(phi) * np.cos(phi)) / phi**3
    deriv = [c * (2 * k + 1) for k, c in enumerate(_K_COEF[1:])]  # d/dphi of phi^(2k+1)
    return np.where(small, _series(phi, deriv, 0), direct)


def _dj_over_phi3(phi: np.ndarray) -> np.ndarray:
    """d/dphi [J / phi^3] = J'/phi^3 - 3 J/phi^4 with J' = 2 sin(phi) K(phi)."""
    small = phi < _SERIES
    with np.errstate(divide="ignore", invalid="ignore"):
        K = phi - np.sin(phi) * np.cos(phi)
        J = 1.5 * np.sin(phi) + np.sin(3 * phi) / 6 - 2 * phi * np.cos(phi)
        direct = 2 * np.sin(phi) * K / phi**3 - 3 * J / phi**4
    deriv = [c * (2 * k + 2) for k, c in enumerate(_J_COEF[2:])]  # d/dphi of phi^(2k+2)
    return np.where(small, _series(phi, deriv, 1), direct)


def membrane_volume(L, r: float, L_f: float, bulge: int) -> np.ndarray:
    """Volume enclosed by one revolved circular-arc membrane between the plates [m^3].

    Parameters
    ----------
    L : plate distance [m], 0 < L <= L_f.   r : connection radius [m].
    L_f : fibre length [m].   bulge : +1 outwards, -1 inwards.
    """
    L = np.asarray(L, dtype=float)
    return _volume(L, inverse_sinc(L / L_f), r, L_f, bulge)


def membrane_volume_derivative(L, r: float, L_f: float, bulge: int) -> np.ndarray:
    """dV/dL of :func:`membrane_volume` [m^2]; -> -inf or +inf as L -> L_f."""
    L = np.asarray(L, dtype=float)
    return _volume_derivative(inverse_sinc(L / L_f), r, L_f, bulge)


def _volume(L: np.ndarray, phi: np.ndarray, r: float, L_f: float, bulge: int) -> np.ndarray:
    # R^2 K = L_f^2/4 * K/phi^2 ;  R^3 J = L_f^3/8 * J/phi^3
    return np.pi * (r * r * L + bulge * r * L_f**2 / 2 * _k_over_phi2(phi) + L_f**3 / 8 * _j_over_phi3(phi))


def _volume_derivative(phi: np.ndarray, r: float, L_f: float, bulge: int) -> np.ndarray:
    dV_dphi = np.pi * (bulge * r * L_f**2 / 2 * _dk_over_phi2(phi) + L_f**3 / 8 * _dj_over_phi3(phi))
    with np.errstate(divide="ignore", invalid="ignore"):
        dphi_dL = 1.0 / (L_f * sinc_derivative(phi))
        return np.pi * r * r + np.where(dV_dphi == 0, 0.0, dV_dphi * dphi_dL)


@dataclass(frozen=True)
class DeadVolumes:
    """Constant volumes of ports and head passages added to each chamber [m^3]."""

    c: float = 0.0
    i: float = 0.0
    e: float = 0.0

    def __post_init__(self) -> None:
        for name in ("c", "i", "e"):
            value = float(as_finite_array(f"dead_volume_{name}", getattr(self, name)))
            if value < 0:
                raise InvalidInputError(f"dead_volume_{name}", f"must be >= 0; got {value!r} m^3")
            object.__setattr__(self, name, value)

    def as_array(self) -> np.ndarray:
        return np.array([self.c, self.i, self.e])


def chamber_volumes(L, geometry: Geometry, dead: DeadVolumes = DeadVolumes()) -> np.ndarray:
    """Gas volumes (V_c, V_i, V_e) of the three chambers [m^3], stacked on the first axis.

    ``dead`` volumes are added to the membrane volumes; see the module notes for the
    membrane shapes assumed.
    """
    return chamber_volumes_and_derivatives(L, geometry, dead)[0]


def empty_chamber_error(L: float, V, member: int | None = None) -> ModelDomainError:
    """The error for a chamber of no volume (V the three volumes at the plate distance L): the central
    membrane's inward bulge, a circular arc of its own fibre length, reaches the axis, where the
    model's revolved arc no longer encloses the central chamber (the internal chamber's volume then
    comes out negative)."""
    who = "" if member is None else f"of member {member} "
    volumes = ", ".join(f"{v:.3g}" for v in np.asarray(V, dtype=float))
    return ModelDomainError("geometry", f"{who}has a chamber of no volume at L = {float(L):.6g} m (V_c, V_i, V_e = "
                            f"{volumes} m^3): the central membrane's bulge reaches the axis at this L (a larger "
                            f"r_c, or a plate distance nearer L_fc, keeps it clear)")


def chamber_volume_derivatives(L, geometry: Geometry) -> np.ndarray:
    """(dV_c/dL, dV_i/dL, dV_e/dL) [m^2], stacked on the first axis."""
    return chamber_volumes_and_derivatives(L, geometry)[1]


def chamber_volumes_and_derivatives(L, geometry: Geometry, dead: DeadVolumes = DeadVolumes()):
    """(volumes, dV/dL) of the three chambers, as :func:`chamber_volumes` and
    :func:`chamber_volume_derivatives`, with phi computed once (the simulation needs both at
    every step)."""
    L = as_finite_array("L", L)
    _check_length_domain(L, geometry.L_f, "L")
    g = geometry
    phi_c = inverse_sinc(L / g.L_fc)
    phi_e = phi_c if np.array_equal(g.L_fe, g.L_fc) else inverse_sinc(L / g.L_fe)
    cylinder, d_cyl = np.pi * g.r_i**2 * L, np.pi * g.r_i**2
    V_c = _volume(L, phi_c, g.r_c, g.L_fc, -1)
    V_e = _volume(L, phi_e, g.r_e, g.L_fe, +1) - cylinder
    dV_c = _volume_derivative(phi_c, g.r_c, g.L_fc, -1)
    dV_e = _volume_derivative(phi_e, g.r_e, g.L_fe, +1) - d_cyl
    volumes = np.stack([V_c + dead.c, cylinder - V_c + dead.i, V_e + dead.e])
    return volumes, np.stack([dV_c, d_cyl - dV_c, dV_e])


def volumes_between_samples(V_0, V_1, dV_dL_0, dV_dL_1, delta_L, s, h):
    """(V, dV/dt) at the fraction ``s`` in [0, 1] of a sample interval of ``h`` [s] over which the
    plate distance changes linearly by ``delta_L`` [m]: the cubic Hermite interpolant of V(L(t))
    through the exact volumes V_0, V_1 [m^3] and rates dV/dL (times delta_L) at both samples. Its
    error is of order delta_L^4 d^4V/dL^4 / 384; at the samples it is exact. Arrays broadcast."""
    m0, m1 = dV_dL_0 * delta_L, dV_dL_1 * delta_L
    s2, s3 = s * s, s * s * s
    V = (2 * s3 - 3 * s2 + 1) * V_0 + (s3 - 2 * s2 + s) * m0 + (3 * s2 - 2 * s3) * V_1 + (s3 - s2) * m1
    dV_dt = ((6 * s2 - 6 * s) * (V_0 - V_1) + (3 * s2 - 4 * s + 1) * m0 + (3 * s2 - 2 * s) * m1) / h
    return V, dV_dt
