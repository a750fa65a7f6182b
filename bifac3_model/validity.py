"""Validity of an operating point: named warnings a caller can show (MODEL_NOTES)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ValidityWarning:
    """A model assumption that fails at some operating points.

    Attributes
    ----------
    code : stable identifier (``phi_past_half_circle``, ``intermediate_collapse``,
        ``pressure_reversal``, ``membranes_touching``, ``left_domain``...).
    message : a sentence for the user.
    count : number of points concerned.  indices : the first (at most 20) flat indices.
    """

    code: str
    message: str
    count: int
    indices: tuple[int, ...]


def _warning(code: str, message: str, mask: np.ndarray) -> ValidityWarning | None:
    mask = np.asarray(mask, dtype=bool).reshape(-1)
    if not mask.any():
        return None
    idx = np.flatnonzero(mask)
    return ValidityWarning(code, message, int(idx.size), tuple(int(i) for i in idx[:20]))


def check_validity(L, p_c, p_i, p_e, geometry, params=None) -> list[ValidityWarning]:
    """Every model assumption that fails at the given operating points.

    Parameters
    ----------
    L : plate distance [m].  p_c, p_i, p_e : gauge pressures [Pa].
    geometry : :class:`~bifac3_model.geometry.Geometry` or ``SimplifiedGeometry``.
    params : identified parameters; their angle corrections shift the half-circle limit.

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
    from .forces import operating_points
    from .geometry import inverse_sinc, membrane_sag

    op = operating_points(L, p_c, p_i, p_e, geometry)
    g = geometry
    c_e = params.c_e if params is not None else 0.0
    c_c = params.c_c if params is not None else 0.0
    phi_e = inverse_sinc(op.L / g.L_fe)
    phi_c = inverse_sinc(op.L / g.L_fc)
    dp_c = op.p_i - op.p_c
    found = [
        _warning(
            "phi_past_half_circle",
            "the membrane angle exceeds pi/2 (L/L_f below 2/pi for the ideal model): the arc is more "
            "than a half circle and the membrane pushes the plates apart; the model's shape "
            "hypothesis is stretched beyond what the paper validated",
            ((phi_e + c_e > np.pi / 2) & (op.p_e != 0)) | ((phi_c + c_c > np.pi / 2) & (dp_c != 0)),
        ),
        _warning(
            "intermediate_collapse",
            "p_e > p_i: the intermediate membrane collapses (hypothesis 3 fails); the forces and "
            "volumes computed here do not describe the actuator",
            op.p_e > op.p_i,
        ),
        _warning(
            "pressure_reversal",
            "a membrane pressure difference is reversed (p_c > p_i, or p_e below ambient): the "
            "membrane bulges the other way; its fibres still pull (|dp| is used) but the chamber "
            "volumes keep the design shape",
            (dp_c < 0) | (op.p_e < 0),
        ),
    ]
    sag_c = membrane_sag(phi_c, g.L_fc)
    sag_e = membrane_sag(phi_e, g.L_fe)
    touching = (
        ((dp_c > 0) & (sag_c >= g.r_c))  # inward bulge of the central membrane reaches the axis
        | ((dp_c < 0) & (sag_c >= g.r_i - g.r_c))  # outward bulge reaches the intermediate membrane
        | ((op.p_e < 0) & (sag_e >= g.r_e - g.r_i))  # inward external bulge reaches it
    )
    found.append(
        _warning(
            "membranes_touching",
            "a membrane's bulge reaches the axis or a neighbouring membrane: the geometry of the "
            "model is impossible at these points",
            touching,
        )
    )
    return [w for w in found if w is not None]
