"""The imperfections of a real bench in the synthetic static campaign: several sweep speeds, a lagging
and drifting load cell, spikes of a loose connector, extensible fibres.

Expected values come from closed forms (a first-order lag on a ramp, eq. (18), eq. (21) written out
with its own root finding) or from an independent integration, not from the code under test."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import bifac3_model as bm
from bifac3_model.identification.dataset import Dataset
from bifac3_model.identification.testbench import CampaignTruth, synthetic_campaign_with_truth
from bifac3_model.model.effects import LIBRARY, Effect, augmented_force
from bifac3_model.modes import mode_pressures

P = bm.PROTOTYPE
G, ID = P.geometry, P.identified
QUIET = bm.Noise(F=0.0, L=0.0, p=0.0)
BENCH_NOISE = bm.Noise()
FIELDS = ("t", "L", "p_c", "p_i", "p_e", "F", "sweep_ids", "directions")
SENSORS = [Effect("load_cell_gain", (0.02,)), Effect("load_cell_offset", (3.0,))]


def assert_same_dataset(a: Dataset, b: Dataset, fields=FIELDS):
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name


def _pre_fault_campaign(geometry, params, effects=(), *, pressures=(25e3, 50e3, 100e3, 150e3),
                        modes=("tension", "compression_a", "compression_b"), reduced_lengths=(0.75, 0.97),
                        samples_per_sweep=23, exhausted_sweeps=1, speed=1e-3, noise=BENCH_NOISE, seed=0,
                        extra_force=None):
    """synthetic_campaign without the bench imperfections (a verbatim copy of its body without them)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(*reduced_lengths, samples_per_sweep)
    L_up = x * geometry.L_f
    runs = [("exhausted", 0.0)] * exhausted_sweeps + [(m, p) for m in modes for p in pressures]
    t0, rows, sweep = 0.0, [], []
    dt = (L_up[1] - L_up[0]) / speed
    for k, (mode, level) in enumerate(runs):
        pc, pi, pe = mode_pressures(mode if mode != "exhausted" else "tension", level)
        for d, path in ((1.0, L_up), (-1.0, L_up[::-1])):
            t = t0 + dt * np.arange(path.size)
            t0 = t[-1] + dt
            rows.append((t, path, np.full(path.size, pc), np.full(path.size, pi), np.full(path.size, pe),
                         np.full(path.size, d)))
            sweep.append(np.full(path.size, 2 * k + (d < 0)))
    t, L, p_c, p_i, p_e, direction = (np.concatenate(c) for c in zip(*rows, strict=True))
    first = np.flatnonzero(np.r_[False, np.diff(np.concatenate(sweep)) != 0])
    direction[first] = direction[first - 1]
    direction[0] = 0.0
    F = augmented_force(L, p_c, p_i, p_e, geometry, params, [e for e in effects if LIBRARY.get(e.name) is None
                                                             or LIBRARY[e.name].stage == "force"],
                        direction=direction, measured=False)
    if extra_force is not None:
        F = F + extra_force(L, p_c, p_i, p_e, direction)
    p_meas = [p_c.copy(), p_i.copy(), p_e.copy()]
    for e in effects:
        spec = LIBRARY.get(e.name)
        if spec is not None and spec.stage == "input":
            k = "cie".index(e.name[-1])
            p_meas[k] = p_meas[k] * (1.0 + e.values[1]) + e.values[0]
        elif spec is not None and spec.stage == "output":
            F = F * (1.0 + e.values[0]) if e.name == "load_cell_gain" else F + e.values[0]
    data = Dataset(t=t, L=L + rng.normal(0, noise.L, L.size), p_c=p_meas[0] + rng.normal(0, noise.p, L.size),
                   p_i=p_meas[1] + rng.normal(0, noise.p, L.size), p_e=p_meas[2] + rng.normal(0, noise.p, L.size),
                   F=F + rng.normal(0, noise.F, L.size))
    return data, np.concatenate(sweep)


OLD_CALLS = [
    ((), {}),
    ((Effect("friction", (15.0,)), Effect("nonlinear_stiffness", (1e7,)), Effect("pressure_sensor_i", (500.0, 0.01)),
      *SENSORS), {"seed": 3, "extra_force": lambda L, pc, pi, pe, d: 1e3 * (L - 0.07) + 2.0 * d}),
    ((), {"speed": 2e-3, "samples_per_sweep": 31, "exhausted_sweeps": 2, "pressures": (50e3,),
          "modes": ("tension",), "seed": 5}),
]
NEUTRAL = {"speeds": None, "force_lag": 0.0, "force_drift": 0.0, "spikes": (0.0, 0.0), "fibre_compliance": 0.0}


@pytest.mark.parametrize("effects, kwargs", OLD_CALLS)
def test_options_off_give_the_campaign_of_before_bit_for_bit(effects, kwargs):
    """Off (by default, or set explicitly to their neutral values, one speed given as `speeds`), the
    imperfection options leave every array of the campaign exactly as the code without them makes it."""
    old_data, old_sweeps = _pre_fault_campaign(G, ID, effects, **kwargs)
    neutral = NEUTRAL | {"speeds": (kwargs.get("speed", 1e-3),)}
    for extra in ({}, NEUTRAL, neutral, {"spikes": (0.0, 50.0)}):
        data, sweeps = bm.synthetic_campaign(G, ID, effects, **kwargs, **extra)
        assert_same_dataset(data, old_data)
        assert sweeps.dtype == old_sweeps.dtype and sweeps.tobytes() == old_sweeps.tobytes()


def test_the_truth_holds_the_campaign_and_what_the_sensors_hid():
    truth = synthetic_campaign_with_truth(G, ID, SENSORS, seed=1)
    data, sweeps = bm.synthetic_campaign(G, ID, SENSORS, seed=1)
    assert isinstance(truth, CampaignTruth)
    assert_same_dataset(truth.data, data)
    assert_array_equal(truth.sweeps, sweeps)
    with pytest.raises(dataclasses.FrozenInstanceError):
        truth.F_true = None
    assert truth.spiked.dtype == bool and not truth.spiked.any()
    # the commanded speed: 1 mm/s, + on the extending (even-numbered: 0, 2, ...) sweeps, - on the others
    assert_array_equal(truth.speed, np.where(sweeps % 2 == 0, 1e-3, -1e-3))
    # F_true is the actuator's force, before the load cell's gain and offset: the quiet reading is 1.02 F + 3 N
    quiet = synthetic_campaign_with_truth(G, ID, SENSORS, noise=QUIET)
    assert_allclose(quiet.data.F, 1.02 * quiet.F_true + 3.0, rtol=1e-14, atol=1e-10)
    assert_array_equal(quiet.F_true, truth.F_true)


# --- speeds ----------------------------------------------------------------------------------

def test_each_run_is_swept_once_per_speed():
    speeds, n = (1e-3, 4e-3), 23
    base, _ = bm.synthetic_campaign(G, ID, noise=QUIET)
    truth = synthetic_campaign_with_truth(G, ID, noise=QUIET, speeds=speeds, samples_per_sweep=n)
    t, s = truth.data.t, truth.sweeps
    assert t.size == 2 * base.t.size == 2 * 13 * 2 * n  # (1 exhausted + 3 modes x 4 levels) runs, 2 directions
    assert (np.diff(t) > 0).all()
    # sweep ids 0, 1, 2, ... in time order, each sweep n consecutive samples
    assert_array_equal(s, np.repeat(np.arange(t.size // n), n))
    dL = (0.97 - 0.75) * G.L_f / (n - 1)
    x = np.linspace(0.75, 0.97, n) * G.L_f
    for j in range(s.max() + 1):
        v = speeds[(j // 2) % 2]  # per run: up and down at 1 mm/s, then up and down at 4 mm/s
        d = 1.0 if j % 2 == 0 else -1.0
        at = s == j
        assert_allclose(np.diff(t[at]), dL / v, rtol=1e-9)
        assert_allclose(truth.speed[at], d * v, rtol=0)
        assert_allclose(truth.data.L[at], x if d > 0 else x[::-1], rtol=1e-15)
        if j:  # one sampling interval of the sweep that ends between two sweeps
            assert t[at][0] - t[s == j - 1][-1] == pytest.approx(dL / speeds[((j - 1) // 2) % 2], rel=1e-9)
    # the same plate positions and pressures at either speed: the quiet forces are the same
    first = (s // 2) % 2 == 0
    assert_array_equal(truth.F_true[first], base.F)
    assert_array_equal(truth.F_true[~first], base.F)


# --- load-cell lag ---------------------------------------------------------------------------

def test_a_lagging_load_cell_trails_a_ramp_by_tau_times_its_slope():
    """Exhausted chambers: the force is eq. (18) alone, k (L - L_f + c_m), linear in L and so in time
    along a sweep at constant speed, dF/dt = +-k v. A first-order lag started on the input, on a ramp
    of slope s, reads y = u - tau s (1 - exp(-(t - t0)/tau)): after a few tau it trails by tau s."""
    tau, speeds, n = 0.25, (1e-3, 3e-3), 201
    truth = synthetic_campaign_with_truth(G, ID, modes=(), noise=QUIET, samples_per_sweep=n, speeds=speeds,
                                          force_lag=tau)
    t, L, F, y = truth.data.t, truth.data.L, truth.F_true, truth.data.F
    assert_allclose(F, ID.k * (L - G.L_f + ID.c_m), rtol=1e-12, atol=1e-9)
    first = truth.sweeps == 0
    s = ID.k * speeds[0]
    assert_allclose(y[first], F[first] - tau * s * (1.0 - np.exp(-(t[first] - t[0]) / tau)), rtol=0, atol=1e-9)
    for j in range(4):  # up and down at 1 mm/s (75 tau long), then at 3 mm/s (25 tau)
        at = truth.sweeps == j
        v = truth.speed[at][0]
        late = at & (t - t[at][0] > 15 * tau)
        assert late.sum() > n // 3
        assert_allclose(y[late] - F[late], -tau * ID.k * v, rtol=0, atol=1e-5)


def test_no_lag_and_a_vanishing_lag_read_the_force_itself():
    base = synthetic_campaign_with_truth(G, ID, noise=QUIET)
    off = synthetic_campaign_with_truth(G, ID, noise=QUIET, force_lag=0.0)
    assert_array_equal(off.data.F, base.data.F)
    assert_array_equal(base.data.F, base.F_true)
    # a first-order lag of an input with slopes |du/dt| <= S never strays more than tau S from it
    tau = 1e-3
    S = np.max(np.abs(np.diff(base.F_true) / np.diff(base.data.t)))
    short = synthetic_campaign_with_truth(G, ID, noise=QUIET, force_lag=tau)
    assert np.max(np.abs(short.data.F - base.F_true)) <= tau * S * (1 + 1e-12)
    assert np.max(np.abs(short.data.F - base.F_true)) > 0.5 * tau * S  # and the steepest jump does


def test_the_lag_matches_a_fine_step_integration_across_the_whole_recording():
    """Tension and compression B sweeps, with the jumps between runs (the input linear between
    consecutive samples, as one recording): tau dy/dt + y = u integrated by DOP853 with small steps on the
    interpolated input, interval by interval; the load cell's gain and offset then act on the lagged reading."""
    tau = 0.6  # s, of the order of the sampling interval (0.86 s)
    truth = synthetic_campaign_with_truth(G, ID, SENSORS, noise=QUIET, modes=("tension", "compression_b"),
                                          pressures=(50e3, 150e3), force_lag=tau)
    t, u = truth.data.t, truth.F_true
    y = [u[0]]
    for k in range(t.size - 1):  # one interval at a time: the input's kinks at the samples are not stepped over
        sol = solve_ivp(lambda time, y: (np.interp(time, t, u) - y) / tau, (t[k], t[k + 1]), [y[-1]],
                        method="DOP853", rtol=1e-12, atol=1e-10, max_step=(t[k + 1] - t[k]) / 10)
        assert sol.success
        y.append(sol.y[0, -1])
    assert_allclose(truth.data.F, 1.02 * np.array(y) + 3.0, rtol=0, atol=1e-7)
    assert np.max(np.abs(truth.data.F - (1.02 * u + 3.0))) > 100.0  # the lag is no small correction here


# --- drift and spikes ------------------------------------------------------------------------

def test_drift_adds_a_ramp_in_time_and_nothing_else():
    drift = 0.05  # N/s
    base = synthetic_campaign_with_truth(G, ID, SENSORS, seed=2)
    drifting = synthetic_campaign_with_truth(G, ID, SENSORS, seed=2, force_drift=drift)
    t = base.data.t
    assert_allclose(drifting.data.F - base.data.F, drift * (t - t[0]), rtol=0, atol=1e-9)
    assert_same_dataset(drifting.data, base.data, ("t", "L", "p_c", "p_i", "p_e"))
    assert_array_equal(drifting.F_true, base.F_true)


def test_spikes_hit_the_asked_fraction_of_samples_and_leave_the_others_alone():
    fraction, amplitude = 0.05, 40.0
    base = synthetic_campaign_with_truth(G, ID, SENSORS, seed=2)
    hit = synthetic_campaign_with_truth(G, ID, SENSORS, seed=2, spikes=(fraction, amplitude))
    n = base.data.t.size
    assert hit.spiked.sum() == round(fraction * n) == 30  # 0.05 x 598 samples = 29.9
    deviation = hit.data.F - base.data.F
    assert_allclose(np.abs(deviation[hit.spiked]), amplitude, rtol=1e-12)
    assert (deviation[hit.spiked] > 0).any() and (deviation[hit.spiked] < 0).any()
    # the noise of every other sample, and every other channel, as without spikes
    assert_array_equal(hit.data.F[~hit.spiked], base.data.F[~hit.spiked])
    assert_same_dataset(hit.data, base.data, ("t", "L", "p_c", "p_i", "p_e"))
    assert_array_equal(hit.F_true, base.F_true)
    again = synthetic_campaign_with_truth(G, ID, SENSORS, seed=2, spikes=(fraction, amplitude))
    assert_array_equal(again.spiked, hit.spiked)
    other = synthetic_campaign_with_truth(G, ID, SENSORS, seed=3, spikes=(fraction, amplitude))
    assert not np.array_equal(other.spiked, hit.spiked)
    every = synthetic_campaign_with_truth(G, ID, SENSORS, seed=2, spikes=(1.0, amplitude))
    assert every.spiked.all()
    assert_allclose(np.abs(every.data.F - base.data.F), amplitude, rtol=1e-12)


# --- extensible fibres -----------------------------------------------------------------------

LAMBDA = 5e-8  # 1/Pa: fibres 0.75 % longer under 150 kPa


@pytest.fixture(scope="module")
def stretched():
    return (synthetic_campaign_with_truth(G, ID, noise=QUIET),
            synthetic_campaign_with_truth(G, ID, noise=QUIET, fibre_compliance=LAMBDA))


def test_fibre_compliance_is_eq_21_on_the_lengthened_fibres(stretched):
    base, truth = stretched
    zero = synthetic_campaign_with_truth(G, ID, noise=QUIET, fibre_compliance=0.0)
    assert_array_equal(zero.F_true, base.F_true)
    d = truth.data
    triples = np.unique(np.column_stack([d.p_c, d.p_i, d.p_e]), axis=0)
    assert len(triples) == 13
    for pc, pi, pe in triples:
        at = (d.p_c == pc) & (d.p_i == pi) & (d.p_e == pe)
        g = bm.Geometry(r_e=G.r_e, r_i=G.r_i, r_c=G.r_c, L_fe=G.L_fe * (1 + LAMBDA * max(pe, 0.0)),
                        L_fc=G.L_fc * (1 + LAMBDA * max(pi - pc, 0.0)))
        rubber = ID.k * (g.L_f - G.L_f)  # eq. (18) keeps the nominal L_f
        assert_allclose(truth.F_true[at], bm.identified_force(d.L[at], pc, pi, pe, g, ID) + rubber, rtol=1e-13,
                        atol=1e-9)


def test_fibre_compliance_against_eq_21_written_out():
    """Tension mode at 150 kPa, L = 0.9 L_f: eq. (7) solved by brentq for each lengthened fibre, then
    eq. (21) = eq. (9) for both membranes with the angles of eqs. (19)-(20), minus eq. (10), plus eq. (18)
    with the nominal L_f (the rubber's unloaded shape)."""
    p = 150e3
    truth = synthetic_campaign_with_truth(G, ID, noise=QUIET, modes=("tension",), pressures=(p,), exhausted_sweeps=0,
                                          reduced_lengths=(0.8, 0.95), samples_per_sweep=7, fibre_compliance=LAMBDA)
    i = 4  # L = 0.9 L_f on the first (extending) sweep
    L = truth.data.L[i]
    assert L == pytest.approx(0.9 * G.L_f, rel=1e-15)
    L_fe = L_fc = G.L_fe * (1 + LAMBDA * p)  # p_e = p and p_i - p_c = p: both fibres carry p
    phi = brentq(lambda a: np.sin(a) / a - L / L_fe, 1e-9, np.pi / 2)
    ang_e, ang_c = phi + ID.c_e, phi + ID.c_c
    F = (np.pi * (G.r_e * L_fe * np.cos(ang_e) / ang_e * p + G.r_c * L_fc * np.cos(ang_c) / ang_c * p)
         - np.pi * ((G.r_i**2 - G.r_c**2) * p + (G.r_e**2 - G.r_i**2) * p) + ID.k * (L - G.L_f + ID.c_m))
    assert truth.F_true[i] == pytest.approx(F, rel=1e-10)


def test_longer_fibres_weaken_the_tension_and_leave_compression_a_alone(stretched):
    """Sign from the paper's model: at a given L, eq. (7) gives a larger angle phi for a longer fibre
    L_f = L phi / sin(phi), and the membrane's pull of eq. (9) with eq. (19)/(20) is
    pi r dp L phi cos(phi + c) / (sin(phi) (phi + c)), whose log-derivative in phi,
    1/phi - cot(phi) - tan(phi + c) - 1/(phi + c), is negative for c >= 0 and phi + c < pi/2
    (1/phi - cot(phi) < tan(phi) as sin(2 phi) < 2 phi): a longer fibre bulges more and pulls less
    axially; eq. (18) keeps the nominal L_f. So in tension
    (both membranes loaded) and compression B (the external one) the tensile force drops at every L;
    in compression A (p_c = p_i, p_e = 0) no membrane carries a pressure difference, no fibre is
    stretched and the force stays eq. (14)'s -pA plus eq. (18); the exhausted sweeps do not move either."""
    base, truth = stretched
    d = truth.data
    modes = d.modes()
    for mode in ("tension", "compression_b"):
        at = modes == mode
        assert (truth.F_true[at] < base.F_true[at]).all(), mode
    for mode in ("compression_a", "exhausted"):
        at = modes == mode
        assert at.sum() > 0
        assert_array_equal(truth.F_true[at], base.F_true[at])


def test_fibres_stretched_past_the_model_geometry_are_refused():
    # 1e-6 1/Pa: fibres 15 % longer at 150 kPa, L = 0.75 L_f is then below 2/pi of them (a half circle)
    with pytest.raises(bm.InvalidInputError) as exc:
        synthetic_campaign_with_truth(G, ID, noise=QUIET, fibre_compliance=1e-6)
    assert exc.value.argument == "fibre_compliance"


@pytest.mark.parametrize("kwargs, field", [
    ({"speeds": ()}, "speeds"),
    ({"speeds": (1e-3, 0.0)}, "speeds"),
    ({"speeds": (1e-3, float("nan"))}, "speeds"),
    ({"force_lag": -0.1}, "force_lag"),
    ({"force_drift": float("inf")}, "force_drift"),
    ({"spikes": (1.5, 10.0)}, "spikes"),
    ({"spikes": (0.1, -10.0)}, "spikes"),
    ({"spikes": (0.1,)}, "spikes"),
    ({"fibre_compliance": -1e-8}, "fibre_compliance"),
])
def test_bad_bench_options_name_the_argument(kwargs, field):
    with pytest.raises(bm.InvalidInputError) as exc:
        bm.synthetic_campaign(G, ID, **kwargs)
    assert exc.value.argument == field
