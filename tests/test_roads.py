"""Tests of the ROS-free road core, the road_profile package but road_node (docs/roads.md)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from halfcar_plant.parameters import ParameterError
from road_profile.factory import make_road
from road_profile.iso8608 import (N0, N00, RandomRoad, iso8608_band, iso8608_gd, iso8608_psd,
                                  random_road_variance)
from road_profile.parameters import ROAD_PARAMETERS
from road_profile.shapes import BumpRoad, SineRoad
from road_profile.stack import sample_series, stack_roads
from road_profile.tabulated import TabulatedRoad

DT = 1.0e-3


def grid(duration: float, dt: float = DT) -> np.ndarray:
    """Sample times k dt, 0 <= k dt < duration [s]."""
    return np.arange(int(round(duration / dt))) * dt


# --------------------------------------------------------------------------- parameters

def test_parameter_table_matches_spec():
    specs = {s.name: s for s in ROAD_PARAMETERS}
    assert specs.keys() == {'profile', 'speed', 'wheelbase', 'bump_height', 'bump_length',
                            'sine_amplitude', 'sine_frequency', 'iso_class', 'seed'}
    defaults = {name: s.default for name, s in specs.items()}
    assert defaults == {'profile': 'sine', 'speed': 15.0, 'wheelbase': 3.0,
                        'bump_height': 0.05, 'bump_length': 3.0, 'sine_amplitude': 0.006,
                        'sine_frequency': 1.0, 'iso_class': 'D', 'seed': 1}
    assert specs['profile'].choices == ('bump', 'sine', 'random')
    assert specs['iso_class'].choices == tuple('ABCDEFGH')
    for s in ROAD_PARAMETERS:
        assert '[' in s.description and ']' in s.description, s.name  # states a unit
        assert s.read_only
        s.validate(s.default)  # every default is within its own range


@pytest.mark.parametrize('name, value, expect', [
    ('speed', 100.0, '[0.5, 60]'),
    ('speed', 0.0, '[0.5, 60]'),
    ('speed', 'fast', '[0.5, 60]'),
    ('wheelbase', -1.0, '[0.4, 10]'),
    ('bump_length', 0.0, '[0.1, 100]'),
    ('sine_amplitude', float('nan'), '[0, 0.2]'),
    ('sine_frequency', -1.0, '[0, 100]'),
    ('profile', 'cobbles', 'bump, sine, random'),
    ('iso_class', 'Z', 'A, B, C, D, E, F, G, H'),
    ('iso_class', 'd', 'A, B, C, D, E, F, G, H'),
    ('seed', -1, 'an integer in [0,'),
    ('seed', 1.5, 'an integer in [0,'),
])
def test_bad_parameter_is_refused_with_name_value_and_range(name, value, expect):
    with pytest.raises(ParameterError) as err:
        make_road({name: value})
    msg = str(err.value)
    assert f'road_node.{name}' in msg
    assert repr(value) in msg
    assert expect in msg


def test_unknown_parameter_is_refused():
    with pytest.raises(ParameterError, match=r'road_node\.velocity is not a parameter.*speed'):
        make_road({'velocity': 15.0})


def test_make_road_builds_each_profile_with_its_parameters():
    sine = make_road()
    assert isinstance(sine, SineRoad)
    assert (sine.speed, sine.wheelbase, sine.amplitude, sine.frequency) == (15.0, 3.0, 0.006, 1.0)
    bump = make_road({'profile': 'bump', 'bump_height': 0.08, 'bump_length': 2.0})
    assert isinstance(bump, BumpRoad)
    assert (bump.height, bump.length) == (0.08, 2.0)
    rnd = make_road({'profile': 'random', 'speed': 5.0, 'iso_class': 'C', 'seed': 7}, dt=2e-3)
    assert isinstance(rnd, RandomRoad)
    assert (rnd.iso_class, rnd.seed, rnd.speed) == ('C', 7, 5.0)
    assert rnd.ds == pytest.approx(5.0 * 2e-3)   # grid step = V dt


def test_seed_accepts_integer_valued_float_from_yaml():
    a = make_road({'profile': 'random', 'seed': 3.0})
    b = make_road({'profile': 'random', 'seed': 3})
    t = grid(1.0)
    np.testing.assert_array_equal(sample_series(a, t)[0], sample_series(b, t)[0])


# --------------------------------------------------------------------------- bump and sine

def test_bump_equals_eq34_front_and_rear():
    V, L, H, ell = 15.0, 3.0, 0.05, 3.0
    road = BumpRoad(V, L, H, ell)
    t = grid(1.0)
    z, _ = sample_series(road, t)

    def eq34(tt):
        on = (tt >= 0.0) & (tt <= ell / V)
        return np.where(on, H / 2 * (1 - np.cos(2 * np.pi * V / ell * tt)), 0.0)

    np.testing.assert_allclose(z[:, 0], eq34(t), rtol=0, atol=1e-15)
    np.testing.assert_allclose(z[:, 1], eq34(t - L / V), rtol=0, atol=1e-15)
    assert z[:, 0].max() == pytest.approx(H)
    # the rear is flat until t = L/V = 0.2 s, then it meets the same bump
    assert np.all(z[t < L / V, 1] == 0.0)
    assert z[(t > L / V) & (t < (L + ell) / V), 1].min() > 0.0
    assert np.all(z[t > ell / V + 1e-12, 0] == 0.0)


def test_sine_equals_eq35_front_and_rear():
    V, L, A, f = 15.0, 3.0, 0.006, 1.0
    road = SineRoad(V, L, A, f)
    t = grid(3.0)
    z, _ = sample_series(road, t)
    np.testing.assert_allclose(z[:, 0], A * np.sin(2 * np.pi * f * t), rtol=0, atol=1e-15)
    rear = np.where(t >= L / V, A * np.sin(2 * np.pi * f * (t - L / V)), 0.0)
    np.testing.assert_allclose(z[:, 1], rear, rtol=0, atol=1e-15)
    assert np.all(z[t < L / V, 1] == 0.0)     # flat road: no step under the rear wheel
    assert abs(z[t > L / V, 1]).max() == pytest.approx(A, rel=1e-4)


@pytest.mark.parametrize('road', [
    BumpRoad(15.0, 3.0, 0.05, 3.0), BumpRoad(7.0, 2.7, -0.03, 1.5),
    SineRoad(15.0, 3.0, 0.006, 1.0), SineRoad(4.0, 2.5, 0.01, 3.3)],
    ids=['bump', 'pothole', 'sine', 'sine-3.3Hz'])
def test_rate_is_the_time_derivative(road):
    h = 1e-6
    t = np.linspace(0.0, 2.0, 2001) + 0.37e-3  # avoid the sine's kink at s = 0 exactly
    _, rate = sample_series(road, t)
    zp, _ = sample_series(road, t + h)
    zm, _ = sample_series(road, t - h)
    num = (zp - zm) / (2 * h)
    scale = abs(rate).max()
    assert scale > 0.01
    np.testing.assert_allclose(rate, num, rtol=0, atol=1e-6 * scale)


def test_deterministic_roads_allow_arbitrary_time_order():
    for road in (BumpRoad(), SineRoad()):
        t = np.random.default_rng(0).uniform(-1.0, 3.0, 500)
        z_any = np.array([road.sample(tt)[0] for tt in t])
        z_sorted, _ = sample_series(road, np.sort(t))
        np.testing.assert_array_equal(z_any[np.argsort(t)], z_sorted)


def test_road_samples_are_fresh_arrays_of_shape_2():
    for road in (BumpRoad(), SineRoad(), RandomRoad()):
        z1, r1 = road.sample(0.3)
        assert z1.shape == (2,) and r1.shape == (2,) and z1.dtype == float
        z1[:] = 99.0
        z2, _ = road.sample(0.3)
        assert np.all(z2 != 99.0)


# --------------------------------------------------------------------------- rear = delayed front

@pytest.mark.parametrize('kind', ['bump', 'sine', 'random'])
def test_rear_is_front_delayed_by_wheelbase_over_speed(kind):
    V, L = 15.0, 3.0                       # L/V = 0.2 s = 200 steps: on-grid
    road = make_road({'profile': kind, 'speed': V, 'wheelbase': L})
    t = grid(12.0)
    z, r = sample_series(road, t)
    lag = 200
    if kind == 'random':                   # exactly the same grid values
        np.testing.assert_array_equal(z[lag:, 1], z[:-lag, 0])
        np.testing.assert_array_equal(r[lag:, 1], r[:-lag, 0])
    else:
        np.testing.assert_allclose(z[lag:, 1], z[:-lag, 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(r[lag:, 1], r[:-lag, 0], rtol=0, atol=1e-12)
    assert np.all(z[:lag, 1] == 0.0) and np.all(r[:lag, 1] == 0.0)
    assert abs(z[:, 0]).max() > 1e-3


def test_random_rear_off_grid_delay_is_interpolated_front():
    V, L = 7.0, 3.0                         # L/V = 428.57... steps: off-grid
    t = grid(10.0)
    z, r = sample_series(RandomRoad(V, L, 'D', 3), t)
    front = RandomRoad(V, L, 'D', 3)
    late = t[t >= L / V]
    zf, rf = sample_series(front, late - L / V)
    np.testing.assert_allclose(z[t >= L / V, 1], zf[:, 0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(r[t >= L / V, 1], rf[:, 0], rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- random road

def test_iso8608_classes_and_conventions():
    assert iso8608_band('D') == pytest.approx((512e-6, 1024e-6, 2048e-6))
    assert iso8608_gd('A') == pytest.approx(16e-6)
    assert iso8608_gd('H') == pytest.approx(262144e-6)
    for lo, hi in zip('ABCDEFG', 'BCDEFGH'):
        assert iso8608_gd(hi) == pytest.approx(4 * iso8608_gd(lo))
        assert iso8608_band(hi)[0] == pytest.approx(iso8608_band(lo)[2])  # classes abut
    # n-convention 1024e-6 m^3 at n0 = 0.1 cycle/m is 64e-6 m^3 at Omega0 = 1 rad/m
    assert 2 * math.pi * N0 ** 2 * iso8608_gd('D') == pytest.approx(64e-6, rel=0.01)
    assert iso8608_psd(0.2, 'D') == pytest.approx(1024e-6 / 4)
    assert iso8608_psd(N00, 'D', N00) == pytest.approx(1024e-6 * N0 ** 2 / (2 * N00 ** 2))
    with pytest.raises(ValueError, match='iso_class'):
        iso8608_gd('I')


def _welch_gd_n0(iso_class, speed, seeds, length_m):
    """Welch PSD of the front profile, as Gd(n0)-equivalents per octave band."""
    from scipy.signal import welch

    ds = speed * DT
    n_samples = int(length_m / ds)
    t = np.arange(n_samples) * DT
    psds = []
    for seed in seeds:
        z, _ = sample_series(RandomRoad(speed, 3.0, iso_class, seed), t)
        n, g = welch(z[:, 0], fs=1.0 / ds, nperseg=2 ** 13)
        psds.append(g)
    g = np.mean(psds, axis=0)
    edges = 0.05 * 2.0 ** np.arange(0, 7)            # 0.05 ... 3.2, then 5
    edges = np.append(edges, 5.0)
    equiv, ratio = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (n >= lo) & (n < hi)
        equiv.append(np.mean(g[sel] * (n[sel] / N0) ** 2))        # ISO straight line
        ratio.append(np.mean(g[sel] / iso8608_psd(n[sel], iso_class, N00)))  # with corner
    return np.array(equiv), np.array(ratio)


@pytest.mark.parametrize('iso_class, speed', [('D', 20.0), ('B', 13.0)])
def test_random_road_psd_within_iso8608_class(iso_class, speed):
    equiv, ratio = _welch_gd_n0(iso_class, speed, seeds=(1, 2, 3), length_m=4000.0)
    lower, mean, upper = iso8608_band(iso_class)
    # Gd(n) (n/n0)^2 of every octave band 0.05-5 cycle/m is inside the class
    assert np.all(equiv > lower) and np.all(equiv < upper), equiv / mean
    # and it is the class's geometric mean: a road with twice the PSD (unit two-sided
    # white noise) or half of it would fail here
    np.testing.assert_allclose(ratio, 1.0, rtol=0.2)


def test_random_road_is_reproducible_from_its_seed():
    t = grid(20.0)
    a, ar = sample_series(RandomRoad(5.0, 3.0, 'D', 1), t)
    b, br = sample_series(RandomRoad(5.0, 3.0, 'D', 1), t)
    c, _ = sample_series(RandomRoad(5.0, 3.0, 'D', 2), t)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ar, br)
    assert np.all(a[1:, 0] != c[1:, 0])
    road = RandomRoad(5.0, 3.0, 'D', 1)
    sample_series(road, t)
    road.reset()
    np.testing.assert_array_equal(sample_series(road, t)[0], a)


def test_random_road_does_not_depend_on_block_size():
    t = grid(30.0)
    a, _ = sample_series(RandomRoad(5.0, 3.0, 'E', 9, block=4096), t)
    b, _ = sample_series(RandomRoad(5.0, 3.0, 'E', 9, block=37), t)
    np.testing.assert_array_equal(a, b)


def test_random_road_values_do_not_depend_on_call_pattern():
    t = grid(40.0)
    every, every_rate = sample_series(RandomRoad(5.0, 3.0, 'D', 4, block=256), t)
    rng = np.random.default_rng(0)
    # a sparse increasing subset, with big jumps (many blocks generated at once)
    pick = np.sort(rng.choice(t.size, 300, replace=False))
    pick = np.concatenate([[0], pick[:50], [t.size // 2], pick[50:], [t.size - 1]])
    pick = np.unique(pick)
    sparse, sparse_rate = sample_series(RandomRoad(5.0, 3.0, 'D', 4, block=256), t[pick])
    np.testing.assert_array_equal(sparse, every[pick])
    np.testing.assert_array_equal(sparse_rate, every_rate[pick])
    # repeated times, and times up to `block` steps back (ds = V dt: one step each)
    road = RandomRoad(5.0, 3.0, 'D', 4, block=256)
    for k in range(0, t.size, 997):
        for j in (k, k, max(k - 1, 0), max(k - 256, 0), k):
            z, r = road.sample(t[j])
            np.testing.assert_array_equal(z, every[j])
            np.testing.assert_array_equal(r, every_rate[j])


def test_random_road_memory_is_bounded():
    V, L, block = 60.0, 3.0, 1024
    road = RandomRoad(V, L, 'D', 1, block=block)
    bound = L / road.ds + 2 * block + 3
    sizes = []
    k = 0
    for duration in (1.0, 10.0, 200.0):          # 200 s at 60 m/s: 12 km, 200 000 points
        while k * DT < duration:
            road.sample(k * DT)
            k += 1
        sizes.append(road.buffer_len)
        first, end = road.window
        assert end - first == road.buffer_len
    assert max(sizes) <= bound, sizes
    assert road.window[0] > 190_000                  # old road was dropped ...
    with pytest.raises(ValueError, match='dropped'):  # ... and cannot be asked for again
        road.sample(1.0)
    road.sample((k - 1) * DT)                         # the current time still works
    road.sample(1000.0)                               # a jump of 48 km ahead ...
    assert road.buffer_len <= bound                   # ... holds no more
    assert road.window[0] > 1000.0 * V / road.ds - bound


def test_random_road_starts_flat_at_zero():
    road = RandomRoad(5.0, 3.0, 'H', 5)
    z, r = road.sample(0.0)
    assert z[0] == 0.0 and z[1] == 0.0 and r[1] == 0.0
    assert r[0] != 0.0                                # the front rolls onto the profile
    z, r = road.sample(-1.0)
    assert np.all(z == 0.0) and np.all(r == 0.0)


def test_ou_stationary_variance_and_correlation_match_theory():
    road = RandomRoad(10.0, 3.0, 'D', 11, ds=1.0)
    h = road.heights(0, 400_001)[1000:]              # 400 km, after a 1 km transient
    var = random_road_variance('D')
    assert var == pytest.approx(math.pi * N0 ** 2 * 1024e-6 / (2 * N00))
    assert h.var() == pytest.approx(var, rel=0.06)
    phi = math.exp(-2 * math.pi * N00 * 1.0)
    assert road.phi == pytest.approx(phi)
    r1 = np.corrcoef(h[:-1], h[1:])[0, 1]
    assert abs(r1 - phi) < 0.004
    innov = h[1:] - phi * h[:-1]
    assert innov.std() == pytest.approx(math.sqrt(var * (1 - phi ** 2)), rel=0.01)


def test_ou_transient_from_zero_matches_exact_variance():
    ds, j = 2.0, 5
    phi2j = math.exp(-4 * math.pi * N00 * ds * j)    # 0.25: clearly not stationary yet
    x = np.array([RandomRoad(10.0, 3.0, 'D', s, ds=ds, block=8).heights(j, j + 1)[0]
                  for s in range(3000)])
    expected = random_road_variance('D') * (1 - phi2j)
    assert x.var() == pytest.approx(expected, rel=0.1)
    assert abs(x.mean()) < 4 * math.sqrt(expected / x.size)


def test_random_road_interpolates_linearly_between_grid_points():
    V, ds = 10.0, 0.05                      # 5 samples per grid step
    road = RandomRoad(V, 3.0, 'C', 2, ds=ds)
    t = grid(5.0)
    z, r = sample_series(road, t)
    pts = RandomRoad(V, 3.0, 'C', 2, ds=ds).heights(0, int(V * 5.0 / ds) + 2)
    s_grid = np.arange(pts.size) * ds
    np.testing.assert_allclose(z[:, 0], np.interp(V * t, s_grid, pts), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(z[::5, 0], pts[:t.size // 5])   # on-grid: exact
    seg = np.floor(V * t / ds + 1e-6).astype(int)
    np.testing.assert_allclose(r[:, 0], V * (pts[seg + 1] - pts[seg]) / ds, rtol=1e-12)


def test_random_rate_is_forward_slope_of_the_profile():
    t = grid(20.0)
    z, r = sample_series(make_road({'profile': 'random', 'speed': 5.0}), t)
    np.testing.assert_allclose(r[:-1] * DT, np.diff(z, axis=0), rtol=0, atol=1e-15)
    assert abs(r).max() > 0.01


@pytest.mark.parametrize('kwargs', [
    dict(speed=0.0), dict(speed=float('inf')), dict(wheelbase=-1.0), dict(iso_class='X'),
    dict(seed=-3), dict(seed=1.5), dict(ds=0.0), dict(dt=-1e-3), dict(block=0)])
def test_random_road_constructor_validates(kwargs):
    with pytest.raises(ValueError):
        RandomRoad(**kwargs)


@pytest.mark.parametrize('road, kwargs, message', [
    (BumpRoad, dict(speed=0), 'speed = 0.0: expected a finite number > 0'),
    (BumpRoad, dict(length=0.0, wheelbase=-1), 'length = 0.0: expected a finite number > 0'),
    (BumpRoad, dict(wheelbase=-1, height=math.nan), 'wheelbase = -1.0: expected >= 0'),
    (BumpRoad, dict(height=math.nan), 'height = nan: expected a finite number'),
    (SineRoad, dict(wheelbase=math.inf), 'wheelbase = inf: expected a finite number'),
    (SineRoad, dict(amplitude=-math.inf), 'amplitude = -inf: expected a finite number'),
    (SineRoad, dict(frequency=-2, speed=-1), 'speed = -1.0: expected a finite number > 0'),
    (SineRoad, dict(frequency=-2), 'frequency = -2.0: expected >= 0'),
    (RandomRoad, dict(iso_class='Z', seed=-1),
     "iso_class = 'Z': expected one of A, B, C, D, E, F, G, H"),
    (RandomRoad, dict(wheelbase=-1, iso_class='Z'), 'wheelbase = -1.0: expected >= 0'),
    (RandomRoad, dict(seed=True, dt=0), 'seed = True: expected an integer >= 0'),
    (RandomRoad, dict(dt=0, block=0), 'dt = 0.0: expected a finite number > 0'),
    (RandomRoad, dict(ds=-1, dt=0), 'ds = -1.0: expected a finite number > 0'),
    (RandomRoad, dict(block=2.5), 'block = 2.5: expected an integer >= 1')])
def test_road_constructors_name_the_first_bad_field(road, kwargs, message):
    with pytest.raises(ValueError, match='^' + re.escape(message) + '$'):
        road(**kwargs)


def test_road_constructors_normalise_their_fields():
    bump = BumpRoad(5, 2, 0, 1)
    assert [type(v) for v in (bump.speed, bump.wheelbase, bump.height, bump.length)] == [float] * 4
    assert bump == BumpRoad(5.0, 2.0, 0.0, 1.0)
    sine = SineRoad(np.float32(4), 3, np.int64(0), 2)
    assert [type(v) for v in (sine.speed, sine.amplitude, sine.frequency)] == [float] * 3
    rnd = RandomRoad(5, 3, 'D', seed=3.0, block=np.int64(64))
    assert (type(rnd.seed), type(rnd.block), type(rnd.speed)) == (int, int, float)
    assert (rnd.seed, rnd.block, rnd.ds) == (3, 64, 5 * 1.0e-3)


# --------------------------------------------------------------------------- tabulated, stacked

def test_tabulated_road_hold_and_exact_stamps():
    t = np.array([0.0, 0.1, 0.2, 0.5])
    z = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]])
    r = -z
    road = TabulatedRoad(t, z, r)
    cases = {-1.0: 0, 0.0: 0, 0.05: 0, 0.1: 1, 0.1 - 5e-10: 1, 0.1 - 5e-9: 0, 0.1 + 5e-10: 1,
             0.2: 2, 0.49: 2, 0.5: 3, 7.0: 3}
    for tt, i in cases.items():
        zz, rr = road.sample(tt)
        np.testing.assert_array_equal(zz, z[i], err_msg=f't={tt}')
        np.testing.assert_array_equal(rr, r[i], err_msg=f't={tt}')
    # random order gives the same answers as the sequential cursor path
    for tt in np.random.default_rng(1).uniform(-0.2, 0.7, 300):
        i = max(np.searchsorted(t, tt + 1e-9, side='right') - 1, 0)
        np.testing.assert_array_equal(road.sample(tt)[0], z[i])
    zz, _ = road.sample(0.2)
    zz[:] = 0.0                                       # a copy: the table is untouched
    np.testing.assert_array_equal(road.sample(0.2)[0], z[2])


def test_tabulated_road_replays_a_recorded_road_exactly():
    t = grid(8.0)
    z, r = sample_series(make_road({'profile': 'random'}), t)
    replay = TabulatedRoad(t, z, r)
    z2, r2 = sample_series(replay, t)
    np.testing.assert_array_equal(z2, z)
    np.testing.assert_array_equal(r2, r)
    assert len(replay) == t.size


@pytest.mark.parametrize('args', [
    ([], np.zeros((0, 2)), np.zeros((0, 2))),
    ([0.0, 1.0], np.zeros((2, 2)), np.zeros((3, 2))),
    ([0.0, 1.0], np.zeros(2), np.zeros((2, 2))),
    ([1.0, 0.0], np.zeros((2, 2)), np.zeros((2, 2))),
    ([0.0, np.nan], np.zeros((2, 2)), np.zeros((2, 2))),
])
def test_tabulated_road_rejects_bad_tables(args):
    with pytest.raises(ValueError):
        TabulatedRoad(*args)


def test_stack_roads_side_by_side():
    roads = [RandomRoad(5.0, 3.0, 'D', s) for s in (1, 2, 3)] + [BumpRoad(), SineRoad()]
    singles = [RandomRoad(5.0, 3.0, 'D', s) for s in (1, 2, 3)] + [BumpRoad(), SineRoad()]
    stack = stack_roads(roads)
    assert len(stack) == 5
    for tt in grid(2.0)[::37]:
        z, r = stack.sample(tt)
        assert z.shape == (2, 5) and r.shape == (2, 5)
        for j, road in enumerate(singles):
            zj, rj = road.sample(tt)
            np.testing.assert_array_equal(z[:, j], zj)
            np.testing.assert_array_equal(r[:, j], rj)
    with pytest.raises(ValueError):
        stack_roads([])


def test_stack_roads_accepts_any_object_with_sample():
    class Flat:
        def sample(self, t):
            return np.array([t, -t]), np.array([1.0, -1.0])

    stack = stack_roads([Flat(), SineRoad()])
    z, r = stack.sample(0.25)
    np.testing.assert_array_equal(z[:, 0], [0.25, -0.25])
    np.testing.assert_array_equal(r[:, 0], [1.0, -1.0])
    np.testing.assert_array_equal(z[:, 1], SineRoad().sample(0.25)[0])


@pytest.mark.parametrize('road', [BumpRoad(), SineRoad(), RandomRoad(),
                                  TabulatedRoad([0.0, 1.0], [[1, 2], [3, 4]], [[5, 6], [7, 8]])],
                         ids=['bump', 'sine', 'random', 'tabulated'])
def test_values_agree_with_sample(road):
    for tt in grid(1.5)[::50]:
        z, r = road.sample(tt)
        assert road.values(tt) == (z[0], z[1], r[0], r[1])


def test_module_uses_no_global_rng(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError('global numpy RNG used')

    for name in ('seed', 'rand', 'randn', 'normal', 'standard_normal', 'random'):
        monkeypatch.setattr(np.random, name, forbidden)
    z, _ = sample_series(make_road({'profile': 'random'}), grid(5.0))
    assert abs(z).max() > 0.0


def _grid_reference(t, gps, lag, base, buf):
    """The interpolant of `road_profile.grid` written with branches, in plain Python: snap to
    the grid within 1e-6 of a step, flat road before index 0, the slope of the segment ahead."""
    out = []
    for g in (t * gps, t * gps - lag):
        j = math.floor(g)
        frac = g - j
        if frac < 1e-6:
            frac = 0.0
        elif frac > 1.0 - 1e-6:
            j += 1
            frac = 0.0
        if j < 0:
            out.append((0.0, 0.0))
            continue
        h0 = buf[j - base]
        dh = buf[j + 1 - base] - h0
        out.append((h0 + frac * dh, gps * dh))
    (zf, rf), (zr, rr) = out
    return zf, zr, rf, rr


@pytest.mark.parametrize('k0, dt, gps, lag, base', [(0, 1e-3, 1000.0, 2500.0, 0),
                                                     (12345, 1e-3, 777.7, 1234.567, 0),
                                                     (0, 2e-3, 333.3, 77.25, 0),
                                                     (9000, 1e-3, 1000.0, 2500.0, 4000)])
def test_grid_block_is_the_branchy_interpolant_bit_for_bit(k0, dt, gps, lag, base):
    """`grid_block` (one loop of selects and gathers) and `grid_values` give, at every step,
    the bits of the definition with branches: on-grid samples (gps dt = 1: every step snaps,
    from either side), the rear wheel before the road starts (flat), off-grid rates."""
    from road_profile.grid import grid_block, grid_values
    buf = np.random.default_rng(7).normal(size=60_000)
    n = 4000
    out = np.empty((n, 4))
    grid_block(k0, dt, gps, lag, base, buf, out)
    ref = np.array([_grid_reference((k0 + i) * dt, gps, lag, base, buf) for i in range(n)])
    np.testing.assert_array_equal(out, ref)
    one = np.array([grid_values((k0 + i) * dt, gps, lag, base, buf) for i in range(0, n, 13)])
    np.testing.assert_array_equal(one, ref[::13])
    assert (ref[:, 1] == 0.0).any() == (k0 * dt * gps < lag)   # the flat start is exercised


# ------------------------------------------------- a fresh road's first block, kept

def test_a_fresh_roads_first_block_comes_kept_and_the_road_goes_on_as_if_generated():
    """`first_blocks`: the second of two alike fresh roads takes the grid of its first block
    from the table (no generation), with the state after it: its samples, next blocks,
    window and errors are those of a road that generated everything itself."""
    from road_profile import first_blocks
    table = first_blocks.FIRST_BLOCKS
    table.clear()
    dt = 1e-3
    ref = RandomRoad(speed=10.0, seed=7)
    want = [ref.sample_block(0, 3000, dt), ref.sample_block(3000, 2500, dt)]
    want_window = ref.window
    with pytest.raises(ValueError, match='dropped') as ref_err:
        ref.sample_block(0, 10, dt)
    hits = table.hits
    road = RandomRoad(speed=10.0, seed=7)
    first = road.sample_block(0, 3000, dt)
    assert table.hits == hits + 1
    np.testing.assert_array_equal(first, want[0])
    first[:] = 0.0   # its own array
    np.testing.assert_array_equal(road.sample_block(3000, 2500, dt), want[1])
    assert road.window == want_window
    with pytest.raises(ValueError, match='dropped') as err:
        road.sample_block(0, 10, dt)
    assert str(err.value) == str(ref_err.value)
    again = RandomRoad(speed=10.0, seed=7)
    np.testing.assert_array_equal(again.sample_block(0, 3000, dt), want[0])
    # another seed, speed, start or length is another road or block: generated
    for other, k0, n in ((RandomRoad(speed=10.0, seed=8), 0, 3000),
                         (RandomRoad(speed=5.0, seed=7), 0, 3000),
                         (RandomRoad(speed=10.0, seed=7), 0, 2999),
                         (RandomRoad(speed=10.0, seed=7), 1, 3000)):
        hits = table.hits
        got = other.sample_block(k0, n, dt)
        assert table.hits == hits
        if other.seed == 7 and other.speed == 10.0:   # the same road: the same samples
            np.testing.assert_array_equal(got[:2999 - k0], want[0][k0:2999])
    road.reset()   # fresh again: the kept block again
    hits = table.hits
    np.testing.assert_array_equal(road.sample_block(0, 3000, dt), want[0])
    assert table.hits == hits + 1


def test_a_kept_first_block_is_read_in_place_and_copied_only_when_the_road_goes_on():
    """The restored road reads the table's grid itself (a study's 10 s run copies nothing);
    going on beyond it, the road copies it first: the table's grid stays as it was."""
    from road_profile import first_blocks
    first_blocks.FIRST_BLOCKS.clear()
    dt = 1e-3
    RandomRoad(speed=5.0, seed=3).sample_block(0, 4000, dt)
    road = RandomRoad(speed=5.0, seed=3)
    road.sample_block(0, 4000, dt)
    kept = next(iter(first_blocks.FIRST_BLOCKS._table.values()))[0]
    assert road._buf is kept
    before = kept.copy()
    first_blocks.FIRST_BLOCKS.clear()   # the reference generates everything itself
    ref = RandomRoad(speed=5.0, seed=3)
    want = [ref.sample_block(0, 4000, dt), ref.sample_block(4000, 6000, dt)]
    np.testing.assert_array_equal(road.sample_block(4000, 6000, dt), want[1])
    assert road._buf is not kept and road.buffer_len == ref.buffer_len
    np.testing.assert_array_equal(kept, before)


@pytest.mark.parametrize('make', [lambda: RandomRoad(speed=8.0, seed=2),
                                  lambda: BumpRoad(), lambda: SineRoad()])
def test_sample_block_writes_into_out_the_samples_it_would_return(make):
    """`sample_block(..., out=)` (a batch's buffer row): the same samples, in place; an `out`
    of the wrong shape, type or layout is one line that says what is expected."""
    dt = 1e-3
    want = make().sample_block(100, 700, dt)
    buf = np.full((2, 700, 4), np.nan)
    got = make().sample_block(100, 700, dt, out=buf[1])
    assert got is buf[1] or np.shares_memory(got, buf[1])
    np.testing.assert_array_equal(buf[1], want)
    assert np.isnan(buf[0]).all()
    for bad in (np.empty((699, 4)), np.empty((700, 4), np.float32), np.empty((4, 700)).T):
        with pytest.raises(ValueError, match=r'expected a C-contiguous float64 array of shape '
                                             r'\(700, 4\)'):
            make().sample_block(100, 700, dt, out=bad)


def test_the_first_blocks_table_keeps_its_byte_bound_least_recently_used_out():
    from road_profile.first_blocks import FirstBlocks
    table = FirstBlocks(max_bytes=3 * 8000 + 100)
    state = lambda v: (np.full(1000, v), 1000, 0, 1000, {})   # noqa: E731
    for key in 'abc':
        table.put(key, state(1.0))
    assert len(table) == 3 and table.nbytes == 3 * 8000
    assert table.get('a') is not None          # a is now the most recent
    table.put('d', state(2.0))                 # b, the least recently used, goes
    assert table.get('b') is None and len(table) == 3 and table.nbytes <= table.max_bytes
    assert all(table.get(k) is not None for k in 'acd')
    table.put('e', (np.zeros(40_000), 40_000, 0, 1, {}))   # larger than the bound: not kept
    assert table.get('e') is None and len(table) == 3
