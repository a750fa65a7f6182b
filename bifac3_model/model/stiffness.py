"""The force's gradient with respect to the chamber pressures and the regulated stiffness dF/dL.
"""

from __future__ import annotations

import numpy as np

from ..errors import (
    ModelDomainError,
    first_index,
)
from .forces import _membrane_angles, cos_over_angle
from .geometry import sinc_derivative
from .parameters import NO_CORRECTION, AnyGeometry, IdentifiedParameters, operating_points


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
