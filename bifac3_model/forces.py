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
a reversal is reported by :func:`bifac3_model.validity.check_validity` as
``pressure_reversal``.
"""

from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass

import numpy as np

from .errors import InvalidInputError, ModelDomainError, as_finite_array, as_gauge_pressure, first_index
from .geometry import Geometry, SimplifiedGeometry, _check_length_domain, inverse_sinc, sinc_derivative

AnyGeometry = Geometry | SimplifiedGeometry


@dataclass(frozen=True)
class IdentifiedParameters:
    """Corrective parameters of the identified model, eqs. (18)-(20).

    Parameters
    ----------
    k : float
        Axial stiffness of the set of three membranes [N/m], >= 0.
    c_m : float
        Offset of the elastic force, eq. (18): F_k = k (L - L_f + c_m) [m].
    c_e, c_c : float
        Mean errors of the connection angle of the external and central membranes,
        eqs. (19)-(20) [rad]; phi + c must stay positive.
    """

    k: float
    c_m: float
    c_e: float
    c_c: float

    def __post_init__(self) -> None:
        for name in ("k", "c_m", "c_e", "c_c"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))
        if self.k < 0:
            raise InvalidInputError("k", f"must be >= 0 (a membrane stiffness); got {self.k!r} N/m")
        for name in ("c_e", "c_c"):
            value = getattr(self, name)
            if not -np.pi / 2 < value < np.pi / 2:
                raise InvalidInputError(
                    name, f"= {value!r} rad is not a plausible angle correction (|c| < pi/2)"
                )

    def as_dict(self) -> dict[str, float]:
        return {"k": self.k, "c_m": self.c_m, "c_e": self.c_e, "c_c": self.c_c}


NO_CORRECTION = IdentifiedParameters(k=0.0, c_m=0.0, c_e=0.0, c_c=0.0)
"""The identified model with these parameters is the ideal model."""


@dataclass(frozen=True)
class OperatingPoints:
    """Validated, broadcast operating points (L [m], p_c, p_i, p_e [Pa gauge])."""

    L: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray


def operating_points(L, p_c, p_i, p_e, geometry: AnyGeometry) -> OperatingPoints:
    """Validate and broadcast the four operating-point arrays against ``geometry``."""
    L = as_finite_array("L", L)
    pressures = {n: as_gauge_pressure(n, v) for n, v in (("p_c", p_c), ("p_i", p_i), ("p_e", p_e))}
    try:
        L, pc, pi_, pe = np.broadcast_arrays(L, *pressures.values())
    except ValueError:
        shapes = ", ".join(f"`{n}` {np.shape(v)}" for n, v in (("L", L), *pressures.items()))
        raise InvalidInputError("L", f"and the pressures have shapes that do not broadcast: {shapes}") from None
    _check_length_domain(L, geometry.L_f, "L")
    return OperatingPoints(L, pc, pi_, pe)


def cos_over_angle(angle) -> np.ndarray:
    """cos(a)/a, the shape factor of eq. (9) [1/rad]."""
    with np.errstate(divide="ignore"):
        return np.cos(angle) / angle


def plate_pressure_force(p_c, p_i, p_e, geometry: AnyGeometry) -> np.ndarray:
    """Pressure resultant on the end plate F_p, eq. (10) [N]."""
    g = geometry
    return np.pi * (g.r_c**2 * p_c + (g.r_i**2 - g.r_c**2) * p_i + (g.r_e**2 - g.r_i**2) * p_e)


def noise_corrected_abs(x, sigma) -> np.ndarray:
    """|x| corrected for zero-mean Gaussian noise of standard deviation ``sigma`` on x.

    |x| - sqrt(2/pi) sqrt(2) sigma exp(-x^2 / (2 sigma^2)): for x = 0 + noise its mean is 0 (|x| alone
    would average 0.80 sigma), and it equals |x| to 1e-4 sigma beyond 4.3 sigma. Used only when the
    pressures are noisy measurements (fitting), so that a membrane whose true pressure difference is
    zero (an exhausted chamber, two chambers at the same regulated pressure) is not credited with a
    spurious pull. ``sigma`` may be one per sample.
    """
    x = np.asarray(x, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    if not np.any(sigma > 0):
        return np.abs(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        correction = np.where(sigma > 0, 2.0 / np.sqrt(np.pi) * sigma * np.exp(-0.5 * (x / sigma) ** 2), 0.0)
    return np.abs(x) - correction


def membrane_axial_force(r: float, L_f: float, angle, dp, *, membrane: str, noise: float = 0.0) -> np.ndarray:
    """Axial pull of one fibre membrane, eq. (9) with |dp| (see module notes) [N].

    Parameters
    ----------
    r : connection radius [m].  L_f : fibre length [m].
    angle : membrane angle phi (ideal) or phi + c (identified) [rad].
    dp : pressure difference across the membrane [Pa].
    """
    loaded = (dp != 0) | (noise > 0)
    straight = loaded & (angle <= 0)
    if straight.any():
        raise ModelDomainError(
            "L",
            f"reaches the straight-fibre singularity of the {membrane} membrane{first_index(straight)} "
            "(phi = 0 at L = L_f with a pressure difference across it): the simplified and ideal "
            "models give an unbounded force there; use L < L_f or the identified model",
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.pi * r * L_f * cos_over_angle(angle) * noise_corrected_abs(dp, noise)
    return np.where(loaded, term, 0.0)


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
samples) are kept: a fit evaluates the model thousands of times at the same L with other parameters."""
ANGLE_CACHE_SIZE = 200_000


def _membrane_angles(L: np.ndarray, geometry: AnyGeometry, c_e: float, c_c: float):
    phi_e, phi_c = _fibre_angles(L, geometry)
    return phi_e, phi_c, phi_e + c_e, phi_c + c_c


def _fibre_angles(L: np.ndarray, geometry: AnyGeometry):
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
    (``neighbours``: a :class:`~bifac3_model.dataset.SweepNeighbours`, in fits only; see there why), with
    the noise of that mean."""
    out = []
    for dp, sigma in ((np.asarray(p_i) - np.asarray(p_c), pressure_noise[0]), (np.asarray(p_e), pressure_noise[1])):
        if neighbours is not None and sigma > 0:
            dp, sigma = neighbours.mean_of_others(dp), neighbours.noise_of_mean(sigma)
        out.append((dp, sigma))
    return out


def _force(op: OperatingPoints, geometry: AnyGeometry, params: IdentifiedParameters,
           pressure_noise: tuple[float, float] = (0.0, 0.0), neighbours=None) -> np.ndarray:
    g = geometry
    _, _, ang_e, ang_c = _membrane_angles(op.L, g, params.c_e, params.c_c)
    (dp_c, sig_c), (dp_e, sig_e) = membrane_differences(op.p_c, op.p_i, op.p_e, pressure_noise, neighbours)
    F_mea = membrane_axial_force(g.r_e, g.L_fe, ang_e, dp_e, membrane="external", noise=sig_e)
    F_mca = membrane_axial_force(g.r_c, g.L_fc, ang_c, dp_c, membrane="central", noise=sig_c)
    F_p = plate_pressure_force(op.p_c, op.p_i, op.p_e, g)
    F = F_mea + F_mca - F_p
    if np.any(params.k):  # a ParameterBatch holds arrays
        F = F + elastic_force(op.L, geometry, params)
    return F


def elastic_force(L, geometry: AnyGeometry, params: IdentifiedParameters) -> np.ndarray:
    """Resistance of the membranes to deformation, eq. (18): F_k = k (L - L_f + c_m) [N].

    L_f is the shorter fibre length (both are 85.6 mm on the prototype; the paper does not
    say which to use when they differ).
    """
    return params.k * (np.asarray(L, dtype=float) - geometry.L_f + params.c_m)


def ideal_force(L, p_c, p_i, p_e, geometry: AnyGeometry) -> np.ndarray:
    """Actuator force of the ideal model, eq. (16) [N].

    Actual radii r_e, r_i, r_c and fibre lengths L_fe, L_fc; phi_e, phi_c from eq. (7) with
    each membrane's own fibre length. Valid for 0 < L < min(L_fe, L_fc); at L = L_f the
    membrane term is unbounded unless no pressure difference acts on that membrane.
    """
    return _force(operating_points(L, p_c, p_i, p_e, geometry), geometry, NO_CORRECTION)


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
    """
    return _force(operating_points(L, p_c, p_i, p_e, geometry), geometry, params, pressure_noise, neighbours)


def pressure_gradient(L, p_c, p_i, p_e, geometry: AnyGeometry, params: IdentifiedParameters = NO_CORRECTION):
    """Partial derivatives (dF/dp_c, dF/dp_i, dF/dp_e) of the ideal/identified force [N/Pa] = [m^2].

    Where a membrane's pressure difference is exactly zero the force has a kink (|dp|); the
    mean of the two one-sided slopes is returned there (the membrane term drops out).
    """
    op = operating_points(L, p_c, p_i, p_e, geometry)
    g = geometry
    _, _, ang_e, ang_c = _membrane_angles(op.L, g, params.c_e, params.c_c)
    with np.errstate(divide="ignore", invalid="ignore"):
        m_e = np.where(op.p_e != 0, np.pi * g.r_e * g.L_fe * cos_over_angle(ang_e) * np.sign(op.p_e), 0.0)
        dpc = op.p_i - op.p_c
        m_c = np.where(dpc != 0, np.pi * g.r_c * g.L_fc * cos_over_angle(ang_c) * np.sign(dpc), 0.0)
    dF_dpc = -m_c - np.pi * g.r_c**2
    dF_dpi = m_c - np.pi * (g.r_i**2 - g.r_c**2)
    dF_dpe = m_e - np.pi * (g.r_e**2 - g.r_i**2)
    return dF_dpc, dF_dpi, dF_dpe


def regulated_stiffness(L, p_c, p_i, p_e, geometry: AnyGeometry, params: IdentifiedParameters = NO_CORRECTION):
    """Axial stiffness dF/dL at constant (regulated) chamber pressures [N/m].

    dF/dL = sum over membranes of pi r g'(phi + c) |dp| / sinc'(phi) + k, with g(a) = cos(a)/a
    and dphi/dL = 1 / (L_f sinc'(phi)) from eq. (7). Positive means the tensile force grows as
    the actuator is extended, as for a spring. Unbounded at L = L_f (dphi/dL -> -inf), where
    it raises unless no membrane is loaded.
    """
    op = operating_points(L, p_c, p_i, p_e, geometry)
    g = geometry
    phi_e, phi_c, ang_e, ang_c = _membrane_angles(op.L, g, params.c_e, params.c_c)
    total = np.full(op.L.shape, params.k)
    for r, phi, ang, dp, name in (
        (g.r_e, phi_e, ang_e, op.p_e, "external"),
        (g.r_c, phi_c, ang_c, op.p_i - op.p_c, "central"),
    ):
        loaded = dp != 0
        singular = loaded & (phi <= 0)
        if singular.any():
            raise ModelDomainError(
                "L",
                f"is at the fibre length of the loaded {name} membrane{first_index(singular)}: "
                "the stiffness is unbounded there (dphi/dL -> -inf)",
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            dg = -(ang * np.sin(ang) + np.cos(ang)) / ang**2
            term = np.pi * r * dg / sinc_derivative(phi) * np.abs(dp)
        total = total + np.where(loaded, term, 0.0)
    return total


# --- dimensionless static characteristics, eqs. (13)-(15) and (17) ------------------------


def _reduced_length(x, argument: str = "x") -> np.ndarray:
    x = as_finite_array(argument, x)
    bad = (x <= 0) | (x >= 1)
    if bad.any():
        raise ModelDomainError(
            argument,
            f"= {x[bad].flat[0]!r}{first_index(bad)}: the reduced length L/L_f must lie in (0, 1) "
            "(the dimensionless characteristics are unbounded at L = L_f)",
        )
    return x


def tension_characteristic(x, delta) -> np.ndarray:
    """F/(pA) in tension mode (p_e = p_i = p, p_c = 0), eq. (13): 2 delta cos(phi)/phi [-].

    ``x`` is L/L_f in (0, 1), ``delta`` = L_f/r the slimness ratio.
    """
    phi = inverse_sinc(_reduced_length(x))
    return 2.0 * np.asarray(delta, dtype=float) * cos_over_angle(phi)


def compression_a_characteristic(x, delta=1.0) -> np.ndarray:
    """F/(pA) in compression A mode (p_c = p_i = p, p_e = 0), eq. (14): -1 [-]."""
    x = _reduced_length(x)
    return np.broadcast_to(-1.0, np.broadcast(x, np.asarray(delta)).shape).copy()


def compression_b_characteristic(x, delta) -> np.ndarray:
    """F/(pA) in compression B mode (p_c = p_i = p_e = p), eq. (15): delta cos(phi)/phi - 1 [-]."""
    phi = inverse_sinc(_reduced_length(x))
    return np.asarray(delta, dtype=float) * cos_over_angle(phi) - 1.0


def ideal_tension_characteristic(x, delta, dr_over_r) -> np.ndarray:
    """F/(pA) of the ideal model in tension mode, eq. (17) [-].

    (2 - dr/r) (delta cos(phi)/phi - dr/r), with L_fe = L_fc = L_f, r_e = r,
    dr = r_e - r_c, 0 <= dr/r <= 1 (figure 11).
    """
    phi = inverse_sinc(_reduced_length(x))
    d = as_finite_array("dr_over_r", dr_over_r)
    if ((d < 0) | (d > 1)).any():
        raise InvalidInputError("dr_over_r", "must lie in [0, 1] (0 <= r_c <= r_e)")
    return (2.0 - d) * (np.asarray(delta, dtype=float) * cos_over_angle(phi) - d)
