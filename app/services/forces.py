"""The force models on arrays of operating points: simplified (eq. 12), ideal (eq. 16), identified
(eq. 21), with the effects a request names, and the validity warnings of the points."""

from __future__ import annotations

import numpy as np

import bifac3_model as bm
from bifac3_model.design.detailed import model_force
from bifac3_model.model.effects import moving
from bifac3_model.model.motion import series_motion, series_velocity

from ..schemas import MAX_PLATE_VELOCITY, ForcesIn, build_effects

POINT_ARRAYS = ("L", "p_c", "p_i", "p_e", "t", "dL_dt", "direction")
"""The library's arguments that are the request's ``points`` arrays."""


def forces(body: ForcesIn) -> tuple[np.ndarray, list]:
    """The force [N] at each of ``body.points`` and the validity warnings of those points. An input
    error about a point array names it as the request does (``points.L``)."""
    try:
        return _forces(body)
    except bm.InvalidInputError as exc:  # the library names its argument L; the request's field is points.L
        if exc.argument in POINT_ARRAYS:
            raise type(exc)(f"points.{exc.argument}", exc.reason) from None
        raise


def _forces(body: ForcesIn) -> tuple[np.ndarray, list]:
    geometry = body.geometry.build()
    params = body.identified.build() if body.identified else None
    pts = body.points
    L, p_c, p_i, p_e = (np.asarray(v, dtype=float) for v in (pts.L, pts.p_c, pts.p_i, pts.p_e))
    actuator = geometry  # the warnings are the actuator's: its own radii and fibres, whatever the force model
    if body.model == "simplified":
        geometry = bm.SimplifiedGeometry(r=geometry.r_e, L_f=geometry.L_fc)
    noise = tuple(body.pressure_noise)
    if body.effects or (body.model == "identified" and any(noise)):
        t = None if pts.t is None else np.asarray(pts.t, dtype=float)
        effects = build_effects(body.effects)
        velocity, direction = _motion(pts, t, L, moving(effects))
        F = bm.augmented_force(L, p_c, p_i, p_e, geometry, params, effects, direction=direction,
                               velocity=velocity, t=t, measured=body.measured, pressure_noise=noise)
        infinite = ~np.isfinite(F)
        if infinite.any():  # an effect's coefficient times an input beyond what a float holds
            raise bm.InvalidInputError("effects", f"make the force overflow at point {int(np.argmax(infinite))}: "
                                                  "their parameters and the points give more than a float holds")
    else:
        F = model_force(body.model, L, p_c, p_i, p_e, geometry, params)
    warnings = bm.check_validity(L, p_c, p_i, p_e, actuator, params if body.model == "identified" else None)
    return F, warnings


def _motion(pts, t, L, movers: list[str]):
    """(velocity [m/s] or None, direction or None) of the points. A given velocity (dL_dt) also gives
    the direction of motion (effects.direction_from_velocity: None here); a time series is read as
    the loop reads a recorded one (motion.series_motion: the direction held at a stop or reversal,
    the slope inside each run of one direction), a given `direction` replacing the series' own.
    ``movers``: the effects that act with the motion; a series too short or too fast for them is
    refused."""
    given = np.asarray(pts.direction, dtype=float) if pts.direction is not None else None
    if pts.dL_dt is not None:
        return np.asarray(pts.dL_dt, dtype=float), given
    if t is None:
        return None, given
    if t.size < 3:
        if movers and given is None:
            raise bm.InvalidInputError("points.t", f"has {t.size} time(s): the plate velocity that {', '.join(movers)} "
                                                   "act with is the slope of a series of 3 points or more; for fewer, "
                                                   "send `points.dL_dt` (or `points.direction`)")
        return series_velocity(t, L, given), given
    velocity, direction = series_motion(t, L)
    if given is not None:
        velocity, direction = series_velocity(t, L, given), given
    if movers:
        fast = ~(np.abs(velocity) <= MAX_PLATE_VELOCITY)
        if fast.any():
            j = int(np.argmax(fast))
            raise bm.InvalidInputError(
                "points.t", f"gives the plate a velocity of {velocity[j]:.3g} m/s at point {j}, beyond the "
                            f"+-{MAX_PLATE_VELOCITY:g} m/s of `points.dL_dt`: are the times in s and the lengths in m?")
    return velocity, direction
