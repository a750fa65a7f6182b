import numpy as np
import pytest

import bifac3_model as bm

P = 75e3


def codes(*args, **kwargs):
    return {w.code for w in bm.check_validity(*args, **kwargs)}


def test_paper_modes_inside_the_model(prototype):
    g = prototype.geometry
    L = np.linspace(0.7, 0.99, 30) * g.L_f
    for p in ((0, P, P), (P, P, 0), (P, P, P)):
        assert codes(L, *p, g) == set()


def test_phi_past_half_circle(prototype):
    g = prototype.geometry
    L = np.array([0.5, 0.9]) * g.L_f
    w = bm.check_validity(L, 0, P, P, g)
    past = next(x for x in w if x.code == "phi_past_half_circle")
    assert past.count == 1 and past.indices == (0,)
    # the identified angle corrections reach pi/2 at a longer L
    x = 0.66
    assert "phi_past_half_circle" not in codes(x * g.L_f, 0, P, P, g)
    assert "phi_past_half_circle" in codes(x * g.L_f, 0, P, P, g, prototype.identified)


def test_intermediate_collapse_and_reversal(prototype):
    g = prototype.geometry
    assert "intermediate_collapse" in codes(0.075, 0, 30e3, 60e3, g)
    assert "pressure_reversal" in codes(0.075, 80e3, 40e3, 40e3, g)
    assert "pressure_reversal" in codes(0.075, 0, 0, -20e3, g)


def test_membranes_touching(prototype):
    g = prototype.geometry
    # reversed central bulge of ~15 mm against a 10 mm gap to the intermediate membrane
    assert "membranes_touching" in codes(0.075, 80e3, 40e3, 40e3, g)
    slim = bm.Geometry(r_e=0.02, r_i=0.015, r_c=0.01, L_fe=0.1, L_fc=0.1)
    assert "membranes_touching" in codes(0.07, 0, P, P, slim)  # inward bulge reaches the axis
    assert "membranes_touching" not in codes(0.098, 0, P, P, slim)


def test_warning_fields(prototype):
    w = bm.check_validity([0.075, 0.075], [80e3, 0], [40e3, P], [40e3, P], prototype.geometry)[0]
    assert w.count == 1 and w.indices == (0,) and w.message


@pytest.mark.parametrize("bad", [float("nan"), -2e5])
def test_validity_rejects_bad_input(prototype, bad):
    with pytest.raises(ValueError, match="`p_i`"):
        bm.check_validity(0.07, 0, bad, 0, prototype.geometry)


def _reference_warnings(L, p_c, p_i, p_e, g, params=None, along=None, pressure_scale=None):
    """The four warnings' definitions written out in numpy, point by point (the rules of the
    check_validity docstring), with their ranges found by a plain Python scan."""
    L, p_c, p_i, p_e = np.broadcast_arrays(*(np.asarray(v, float) for v in (L, p_c, p_i, p_e)))
    scale = max(np.abs(p_c).max(), np.abs(p_i).max(), np.abs(p_e).max(), abs(pressure_scale or 0.0))
    tol = max(200.0, 0.01 * scale)
    c_e, c_c = (params.c_e, params.c_c) if params else (0.0, 0.0)
    phi_e, phi_c = bm.inverse_sinc(L / g.L_fe), bm.inverse_sinc(L / g.L_fc)
    sag_e = g.L_fe * (1 - np.cos(phi_e)) / (2 * phi_e)
    sag_c = g.L_fc * (1 - np.cos(phi_c)) / (2 * phi_c)
    dp = p_i - p_c
    masks = {
        "phi_past_half_circle": ((phi_e + c_e > np.pi / 2) & (np.abs(p_e) > tol))
        | ((phi_c + c_c > np.pi / 2) & (np.abs(dp) > tol)),
        "intermediate_collapse": p_e > p_i + tol,
        "pressure_reversal": (dp < -tol) | (p_e < -tol),
        "membranes_touching": ((dp > tol) & (sag_c >= g.r_c)) | ((dp < -tol) & (sag_c >= g.r_i - g.r_c))
        | ((p_e < -tol) & (sag_e >= g.r_e - g.r_i)),
    }
    x = L.reshape(-1) if along is None else np.asarray(along, float).reshape(-1)
    out = {}
    for code, mask in masks.items():
        flagged = [j for j, m in enumerate(mask.reshape(-1)) if m]
        if not flagged:
            continue
        ranges, begin = [], flagged[0]
        for a, b in zip(flagged, flagged[1:] + [None], strict=True):
            if b != a + 1:
                ranges.append((float(x[begin]), float(x[a])))
                begin = b
        out[code] = (len(flagged), tuple(flagged[:20]), tuple(ranges))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_warnings_match_their_definitions_on_random_points(prototype, seed):
    """The compiled flags and stretches against the definitions written out in numpy, over random
    points of the prototype and of a design with unequal fibres (phi_c computed on its own), with and
    without the angle corrections, on L or along a time axis, with runs of flagged points."""
    rng = np.random.default_rng(seed)
    for g in (prototype.geometry, bm.Geometry(r_e=0.03, r_i=0.025, r_c=0.012, L_fe=0.09, L_fc=0.1)):
        for params in (None, prototype.identified):
            n = int(rng.integers(1, 400))
            L = np.sort(rng.uniform(0.05, 1.0, n)) * g.L_f
            P = rng.uniform(-3e4, 2e5, (3, n))
            P[:, rng.random(n) < 0.4] = 0.0
            along = np.cumsum(rng.random(n)) if seed % 2 else None
            ps = 3e5 if seed == 4 else None
            got = {w.code: (w.count, w.indices, w.ranges)
                   for w in bm.check_validity(L, *P, g, params, along=along, axis="t", pressure_scale=ps)}
            assert got == _reference_warnings(L, *P, g, params, along, ps)
            assert got, "the random points flag some warnings"


def test_warnings_of_a_geometry_batch_match_each_design(prototype):
    """A batch of two designs (one per row) warns as each design on its own row, with flat indices."""
    from bifac3_model.model.geometry import GeometryBatch

    other = bm.Geometry(r_e=0.03, r_i=0.025, r_c=0.012, L_fe=0.07, L_fc=0.08)
    g = prototype.geometry
    batch = GeometryBatch(**{f: np.array([[getattr(g, f)], [getattr(other, f)]]) for f in g.as_dict()})
    L = np.array([[0.5, 0.6, 0.9, 0.95]]) * 0.07
    P = np.array([[0.0, 8e4, 8e4, 0.0], [7e4, 4e4, 4e4, 7e4], [7e4, 9e4, 0.0, -2e4]])
    warned = {w.code: w.indices for w in bm.check_validity(np.repeat(L, 2, 0), *P, batch)}
    expected = {}
    for row, design in enumerate((g, other)):
        for w in bm.check_validity(L[0], *P, design):
            expected.setdefault(w.code, []).extend(4 * row + i for i in w.indices)
    assert warned == {c: tuple(i) for c, i in expected.items()} and len(warned) >= 3
