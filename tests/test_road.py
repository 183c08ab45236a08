"""Tests for vbitools.physics.road: ISO 8608 spectra, spectral-representation samples,
exact derivatives, sine / smooth / measured roads and the spec factory.

Every random profile is seeded; every tolerance names where it comes from.
"""

from __future__ import annotations

import math
import tracemalloc

import mpmath
import numpy as np
import pytest
from scipy.signal import welch

from vbitools.physics import road as road_module
from vbitools.physics.road import (
    DEFAULT_WAVENUMBER_BAND,
    ISO8608_CLASSES,
    MeasuredRoad,
    RoadProfile,
    SineRoad,
    SmoothRoad,
    SpectralRoad,
    iso8608_psd,
    iso8608_road,
    road_from_spec,
)

N0 = 0.1                      # ISO 8608 reference spatial frequency, cycle/m
CLASS_A = 16e-6               # ISO 8608:2016 Table 1, class A geometric mean G_d(n0), m^3
N_MIN, N_MAX = DEFAULT_WAVENUMBER_BAND


def band_variance(reference_psd, low, high):
    """Closed form: int_low^high G0 (n/n0)^-2 dn = G0 n0^2 (1/low - 1/high), m^2."""
    return reference_psd * N0**2 * (1.0 / low - 1.0 / high)


@pytest.fixture(scope="module")
def class_a_road():
    return iso8608_road("A", seed=20240607)


@pytest.fixture(scope="module")
def class_a_sample(class_a_road):
    """2 km of class A road at dx = 0.05 m (40 001 points)."""
    dx = 0.05
    x = np.arange(0.0, 2000.0 + dx / 2, dx)
    return dx, x, class_a_road.elevation(x)


# ---------------------------------------------------------------------------
# ISO 8608 classes and PSD
# ---------------------------------------------------------------------------

def test_iso8608_class_geometric_means():
    # ISO 8608:2016 Table 1: G_d(n0) = 16, 64, ..., 262144 x 1e-6 m^3, factor 4 apart.
    expected = {letter: 16e-6 * 4**index for index, letter in enumerate("ABCDEFGH")}
    assert list(ISO8608_CLASSES) == list("ABCDEFGH")
    for letter, value in expected.items():
        assert ISO8608_CLASSES[letter] == pytest.approx(value, rel=1e-15)


def test_iso8608_psd_angular_frequency_form():
    # ISO 8608:2016 Table 1 also gives G_d(Omega_0) at Omega_0 = 1 rad/m:
    # 1, 4, 16, ... x 1e-6 m^3 (rounded).  G_d(Omega) = G_d(n)/(2 pi) with
    # n = Omega/(2 pi); the rounding is 0.5 %, so rtol = 1 %.
    for index, letter in enumerate("ABCDEFGH"):
        g_omega0 = iso8608_psd(1.0 / (2.0 * math.pi), letter) / (2.0 * math.pi)
        assert g_omega0 == pytest.approx(1e-6 * 4**index, rel=0.01)


def test_iso8608_psd_closed_form():
    # G_d(n) = G_d(n0) (n/n0)^-2 (ISO 8608:2016 Eq. 8 with w = 2).
    n = np.array([[0.011, 0.05], [0.1, 2.83]])
    psd = iso8608_psd(n, "C")
    assert psd.shape == n.shape
    np.testing.assert_allclose(psd, 256e-6 * (n / N0) ** -2, rtol=1e-14)
    assert iso8608_psd(N0, "a") == pytest.approx(CLASS_A, rel=1e-15)  # lower case accepted


# ---------------------------------------------------------------------------
# Statistics of a class A sample
# ---------------------------------------------------------------------------

def test_welch_psd_matches_iso8608_in_octave_bands(class_a_sample):
    # Welch (scipy.signal.welch, one-sided density, fs = 1/dx in samples/m)
    # of a 2 km sample gives m^2/(cycle/m) = m^3, directly comparable with
    # G_d.  Band average of G_d over [n, 2n): G0 n0^2 / (2 n^2) (closed form).
    # Tolerance 35 %: a Welch estimate of one 2 km sample scatters by tens of per cent per band
    # (observed deviations < 10 % for 6 seeds).
    dx, _, elevation = class_a_sample
    frequencies, density = welch(elevation, fs=1.0 / dx, nperseg=2**14)  # df = 1.2e-3 cycle/m
    low = 0.02
    while low < 2.56 * (1 - 1e-12):
        in_band = (frequencies >= low) & (frequencies < 2 * low)
        assert np.count_nonzero(in_band) >= 16
        expected = CLASS_A * N0**2 / (2.0 * low**2)
        assert density[in_band].mean() == pytest.approx(expected, rel=0.35), f"octave from {low} cycle/m"
        low *= 2


def test_sample_variance_matches_band_integral(class_a_sample):
    # Closed form of int G_d dn over the band; tolerance 35 % (brief), the
    # 2 km sample spans ~22 periods of the longest wavelength (91 m).
    _, _, elevation = class_a_sample
    assert np.var(elevation) == pytest.approx(band_variance(CLASS_A, N_MIN, N_MAX), rel=0.35)


def test_ensemble_variance_is_midpoint_rule_of_band_integral(class_a_road):
    # sum a_i^2 / 2 = sum G_d(n_i) dn is the midpoint rule for the band
    # integral; for 2000 bins of 1/n^2 its error is ~0.14 % (second-order
    # rule, dn^2/24 * f''/f ~ (dn/n_min)^2/4 at the low end), so rtol = 1 %.
    assert class_a_road.variance == pytest.approx(band_variance(CLASS_A, N_MIN, N_MAX), rel=0.01)
    assert class_a_road.components == 2000


def test_frequencies_are_bin_midpoints(class_a_road):
    spacing = (N_MAX - N_MIN) / 2000
    np.testing.assert_allclose(class_a_road.wavenumbers, N_MIN + (np.arange(2000) + 0.5) * spacing, rtol=1e-14)
    np.testing.assert_allclose(
        class_a_road.amplitudes, np.sqrt(2.0 * iso8608_psd(class_a_road.wavenumbers, "A") * spacing), rtol=1e-14)
    assert np.all((class_a_road.phases >= 0.0) & (class_a_road.phases < 2.0 * math.pi))


def test_period_up_to_common_phase_shift():
    # Documented: r(x + 1/dn) is r(x) with every phase advanced by
    # 2 pi (n_min/dn + 1/2).  Independent construction, round-off tolerance.
    profile = iso8608_road("B", seed=5, components=300)
    spacing = (N_MAX - N_MIN) / 300
    shift = 2.0 * math.pi * (N_MIN / spacing + 0.5)
    shifted = SpectralRoad(profile.wavenumbers, profile.amplitudes, profile.phases + shift)
    x = np.linspace(-20.0, 40.0, 13)
    np.testing.assert_allclose(profile.elevation(x + 1.0 / spacing), shifted.elevation(x),
                               rtol=0, atol=1e-11 * profile.amplitudes.sum())


def test_class_ordering_is_factor_four_in_variance():
    # Same seed: each class has amplitudes 2x the previous (G_d ratio 4,
    # ISO 8608 Table 1), so the whole profile doubles; round-off tolerance.
    x = np.linspace(0.0, 300.0, 3001)
    previous = iso8608_road("A", seed=11, components=400)
    previous_elevation = previous.elevation(x)
    for letter in "BCDEFGH":
        current = iso8608_road(letter, seed=11, components=400)
        assert current.variance == pytest.approx(4.0 * previous.variance, rel=1e-12)
        current_elevation = current.elevation(x)
        np.testing.assert_allclose(current_elevation, 2.0 * previous_elevation, rtol=1e-12, atol=0)
        assert np.var(current_elevation) == pytest.approx(4.0 * np.var(previous_elevation), rel=1e-12)
        previous, previous_elevation = current, current_elevation


def test_same_seed_bit_identical_different_seed_different():
    x = np.linspace(-10.0, 500.0, 4001)
    first = iso8608_road("A", seed=42).evaluate(x)
    again = iso8608_road("A", seed=42).evaluate(x)
    other = iso8608_road("A", seed=43).evaluate(x)
    for a, b, c in zip(first, again, other):
        assert np.array_equal(a, b)
        assert np.max(np.abs(a - c)) > 0.1 * np.std(a)


def test_phases_from_default_rng():
    # Contract: phases are numpy.random.default_rng(seed).uniform(0, 2 pi, N), drawn first.
    expected = np.random.default_rng(7).uniform(0.0, 2.0 * math.pi, size=50)
    np.testing.assert_array_equal(iso8608_road("D", seed=7, components=50).phases, expected)
    np.testing.assert_array_equal(iso8608_road("D", seed=7, components=50, frequency_jitter=0.5).phases, expected)


def test_frequency_jitter_stays_in_bins_and_keeps_statistics():
    components = 2000
    spacing = (N_MAX - N_MIN) / components
    jittered = iso8608_road("A", seed=3, frequency_jitter=1.0)
    midpoints = N_MIN + (np.arange(components) + 0.5) * spacing
    offsets = jittered.wavenumbers - midpoints
    assert np.all(np.abs(offsets) <= 0.5 * spacing)
    assert np.std(offsets) > 0.2 * spacing            # U(-1/2, 1/2) dn has std 0.29 dn
    # Ensemble variance within 1 % (midpoint-rule argument as above, random
    # points inside the bins); sample variance of 1 km within 35 % (brief).
    assert jittered.variance == pytest.approx(band_variance(CLASS_A, N_MIN, N_MAX), rel=0.01)
    x = np.arange(0.0, 1000.0, 0.25)
    assert np.var(jittered.elevation(x)) == pytest.approx(band_variance(CLASS_A, N_MIN, N_MAX), rel=0.35)


# ---------------------------------------------------------------------------
# Exact derivatives and evaluation
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("jitter", [0.0, 0.8])
def test_derivatives_agree_with_central_differences(jitter):
    # Central differences with step h: |D1 - r'| <= h^2/6 max|r'''| and
    # |D2 - r''| <= h^2/12 max|r''''| (Taylor remainder), with
    # max|r^(m)| <= sum a_i (2 pi n_i)^m, plus round-off ~ eps |r| / h^m.
    profile = iso8608_road("A", seed=8, frequency_jitter=jitter)
    x = np.linspace(-30.0, 150.0, 97)
    h = 1e-3
    angular = 2.0 * math.pi * profile.wavenumbers
    bound = lambda m: float(np.sum(profile.amplitudes * angular**m))  # noqa: E731
    eps = np.finfo(float).eps
    elevation_plus = profile.elevation(x + h)
    elevation_minus = profile.elevation(x - h)
    elevation, slope, curvature = profile.evaluate(x)
    first_difference = (elevation_plus - elevation_minus) / (2 * h)
    second_difference = (elevation_plus - 2 * elevation + elevation_minus) / h**2
    slope_tolerance = h**2 / 6 * bound(3) + 10 * eps * bound(0) / h
    curvature_tolerance = h**2 / 12 * bound(4) + 40 * eps * bound(0) / h**2
    np.testing.assert_allclose(slope, first_difference, rtol=0, atol=slope_tolerance)
    np.testing.assert_allclose(curvature, second_difference, rtol=0, atol=curvature_tolerance)
    # The tolerances are meaningful: far below the RMS slope and curvature.
    assert slope_tolerance < 0.01 * np.std(slope)
    assert curvature_tolerance < 0.01 * np.std(curvature)


@pytest.mark.parametrize("jitter", [0.0, 0.5])
def test_cosine_sum_matches_extended_precision(jitter):
    # Independent computation: the same cosine sum in 30-digit mpmath.
    # Double-precision round-off in 2 pi n x at |x| ~ 2 km is ~1e-16 * 4e4 rad
    # per term, so atol = 1e-10 * sum a_i (2 pi n_i)^m is generous yet tight.
    mpmath.mp.dps = 30
    profile = iso8608_road("A", seed=3, components=500, frequency_jitter=jitter)
    x = np.array([-37.3, 0.0, 12.345, 999.9, 1987.654321])
    computed = profile.evaluate(x)
    exact = np.zeros((3, x.size))
    terms = [(mpmath.mpf(float(n)), mpmath.mpf(float(a)), mpmath.mpf(float(p)))
             for n, a, p in zip(profile.wavenumbers, profile.amplitudes, profile.phases)]
    for index, position in enumerate(x):
        position = mpmath.mpf(float(position))
        sums = [mpmath.mpf(0)] * 3
        for n, a, p in terms:
            k = 2 * mpmath.pi * n
            angle = k * position + p
            cosine, sine = mpmath.cos(angle), mpmath.sin(angle)
            sums[0] += a * cosine
            sums[1] -= a * k * sine
            sums[2] -= a * k**2 * cosine
        exact[:, index] = [float(value) for value in sums]
    angular = 2.0 * math.pi * profile.wavenumbers
    for order in range(3):
        atol = 1e-10 * float(np.sum(profile.amplitudes * angular**order))
        np.testing.assert_allclose(computed[order], exact[order], rtol=0, atol=atol)


def test_factorised_and_direct_sums_agree(class_a_road):
    # The fast path (equally spaced frequencies) against the direct cosine
    # sum on the same data: round-off agreement (see the mpmath test).
    x = np.linspace(-100.0, 2500.0, 1501)
    direct = road_module._direct_cosine_sum(
        x, class_a_road.wavenumbers, class_a_road.amplitudes, class_a_road.phases, (0, 1, 2))
    fast = class_a_road.evaluate(x)
    angular = 2.0 * math.pi * class_a_road.wavenumbers
    for order in range(3):
        atol = 1e-10 * float(np.sum(class_a_road.amplitudes * angular**order))
        np.testing.assert_allclose(fast[order], direct[order], rtol=0, atol=atol)


def test_evaluate_matches_single_quantities_and_keeps_shape(class_a_road):
    x = np.linspace(-5.0, 60.0, 24).reshape(2, 3, 4)
    elevation, slope, curvature = class_a_road.evaluate(x)
    assert elevation.shape == slope.shape == curvature.shape == (2, 3, 4)
    # Same algorithm, different GEMM widths: round-off agreement.
    np.testing.assert_allclose(class_a_road.elevation(x), elevation, rtol=0, atol=1e-15)
    np.testing.assert_allclose(class_a_road.slope(x), slope, rtol=0, atol=1e-14)
    np.testing.assert_allclose(class_a_road.curvature(x), curvature, rtol=0, atol=1e-13)
    scalar = class_a_road.evaluate(12.5)
    assert all(np.shape(value) == () for value in scalar)
    np.testing.assert_allclose(scalar[2], class_a_road.curvature([12.5])[0], rtol=0, atol=1e-13)
    assert class_a_road.elevation(np.empty((0, 3))).shape == (0, 3)


def test_chunking_does_not_change_results(class_a_road, monkeypatch):
    x = np.linspace(0.0, 400.0, 1003)
    reference = class_a_road.evaluate(x)
    monkeypatch.setattr(road_module, "_CHUNK_ENTRIES", 5000)   # ~11 points per chunk
    chunked = class_a_road.evaluate(x)
    jittered = iso8608_road("A", seed=1, components=300, frequency_jitter=0.3)
    direct_reference = jittered.evaluate(x)
    monkeypatch.setattr(road_module, "_CHUNK_ENTRIES", 700)    # 2 points per chunk
    for a, b in zip(reference, chunked):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-13)
    for a, b in zip(direct_reference, jittered.evaluate(x)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-13)


def test_evaluation_memory_is_bounded(class_a_road):
    # 1e5 points x 2000 components would be 3.2 GB as one complex matrix;
    # chunked, the peak is the outputs (2.4 MB) plus a chunk (~16 MB).
    x = np.linspace(0.0, 1000.0, 100_000)
    tracemalloc.start()
    try:
        class_a_road.evaluate(x)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64e6


@pytest.mark.slow
def test_two_million_points_memory_bounded(class_a_road):
    x = np.linspace(0.0, 20000.0, 2_000_000)
    tracemalloc.start()
    try:
        elevation, _, _ = class_a_road.evaluate(x)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 150e6                       # outputs 48 MB + chunk
    assert np.var(elevation) == pytest.approx(band_variance(CLASS_A, N_MIN, N_MAX), rel=0.35)


# ---------------------------------------------------------------------------
# Smooth and sine roads
# ---------------------------------------------------------------------------

def test_smooth_road_is_zero():
    x = np.linspace(-3.0, 3.0, 12).reshape(3, 4)
    for value in SmoothRoad().evaluate(x):
        assert value.shape == (3, 4)
        assert np.all(value == 0.0)
    assert isinstance(SmoothRoad(), RoadProfile)


def test_sine_road_closed_forms():
    # r = A sin(2 pi x / L), r' = A (2 pi / L) cos(.), r'' = -A (2 pi / L)^2 sin(.)
    amplitude, wavelength = 0.012, 7.5
    profile = SineRoad(amplitude, wavelength)
    x = np.linspace(-20.0, 20.0, 81)                 # valid before the bridge too
    k = 2.0 * math.pi / wavelength
    elevation, slope, curvature = profile.evaluate(x)
    np.testing.assert_allclose(elevation, amplitude * np.sin(k * x), rtol=0, atol=1e-17)
    np.testing.assert_allclose(slope, amplitude * k * np.cos(k * x), rtol=0, atol=1e-17)
    np.testing.assert_allclose(curvature, -amplitude * k**2 * np.sin(k * x), rtol=0, atol=1e-16)
    # Quarter wavelength: peak elevation, zero slope, curvature -A k^2.
    assert profile.elevation(wavelength / 4) == pytest.approx(amplitude, rel=1e-15)
    assert profile.curvature(wavelength / 4) == pytest.approx(-amplitude * k**2, rel=1e-15)
    assert profile.slope(0.0) == pytest.approx(amplitude * k, rel=1e-15)
    np.testing.assert_array_equal(SineRoad(0.0, 3.0).elevation(x), 0.0)


# ---------------------------------------------------------------------------
# Measured road
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("degree", [5, 3])
def test_measured_road_reproduces_smooth_function(degree):
    # Spline interpolation error of degree k: |(f - s)^(j)| <= C h^(k+1-j) |f^(k+1)|
    # (de Boor, A Practical Guide to Splines, ch. XII); for f = A sin(kx)
    # that is C A k^j (k h)^(k+1-j); C = 1 covers this case with margin.
    amplitude, wavelength, h = 0.01, 5.0, 0.05
    k = 2.0 * math.pi / wavelength
    samples = np.arange(0.0, 30.0 + h / 2, h)
    profile = MeasuredRoad(samples, amplitude * np.sin(k * samples), spline_degree=degree)
    np.testing.assert_allclose(profile.elevation(samples), amplitude * np.sin(k * samples), rtol=0, atol=1e-15)
    x = np.linspace(0.0, 30.0, 601)
    elevation, slope, curvature = profile.evaluate(x)
    exact = [amplitude * np.sin(k * x), amplitude * k * np.cos(k * x), -amplitude * k**2 * np.sin(k * x)]
    for order, (computed, expected) in enumerate(zip((elevation, slope, curvature), exact)):
        tolerance = amplitude * k**order * (k * h) ** (degree + 1 - order)
        np.testing.assert_allclose(computed, expected, rtol=0, atol=tolerance)


def test_measured_road_outside_range_raises():
    samples = np.linspace(0.0, 10.0, 21)
    profile = MeasuredRoad(samples, np.cos(samples) * 1e-3)
    profile.evaluate([0.0, 10.0])              # the ends are inside
    with pytest.raises(ValueError, match=r"x must lie within the measured range \[0\.0, 10\.0\] m, got -0\.5 m"):
        profile.elevation([-0.5, 3.0])
    with pytest.raises(ValueError, match=r"10\.5 m"):
        profile.curvature(10.5)


def test_measured_road_from_file(tmp_path):
    samples = np.linspace(-5.0, 5.0, 41)
    elevations = 1e-3 * np.sin(samples)
    csv = tmp_path / "road.csv"
    csv.write_text("x_m,r_m\n" + "".join(f"{float(x)!r},{float(r)!r}\n" for x, r in zip(samples, elevations)))
    text = tmp_path / "road.txt"
    text.write_text("# measured profile\n" + "".join(f"{float(x)!r}  {float(r)!r}  # sample\n" for x, r in zip(samples, elevations)))
    direct = MeasuredRoad(samples, elevations)
    for path in (csv, text):
        loaded = MeasuredRoad.from_file(path)
        np.testing.assert_array_equal(loaded.positions, samples)
        np.testing.assert_array_equal(loaded.elevations, elevations)
        np.testing.assert_array_equal(loaded.curvature([0.3, 1.7]), direct.curvature([0.3, 1.7]))
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0\n1,0,2\n")
    with pytest.raises(ValueError, match="two columns"):
        MeasuredRoad.from_file(bad)


# ---------------------------------------------------------------------------
# Factory
# ---------------------------------------------------------------------------

def test_road_from_spec_matches_direct_construction():
    spec = {"profile": "iso8608", "class": "A", "seed": 1, "wavenumber_band": [0.011, 2.83]}
    from_spec = road_from_spec(spec)
    direct = iso8608_road("A", seed=1)
    for name in ("wavenumbers", "amplitudes", "phases"):
        np.testing.assert_array_equal(getattr(from_spec, name), getattr(direct, name))
    keywords = road_from_spec("iso8608", road_class="C", seed=4, components=64, wavenumber_band=(0.05, 1.0))
    np.testing.assert_array_equal(
        keywords.amplitudes, iso8608_road("C", seed=4, components=64, wavenumber_band=(0.05, 1.0)).amplitudes)
    assert road_from_spec({"profile": "sine", "amplitude": 0.01, "wavelength": 5}) == SineRoad(0.01, 5.0)
    assert road_from_spec("smooth") == SmoothRoad()


def test_road_from_spec_measured(tmp_path):
    path = tmp_path / "profile.csv"
    path.write_text("".join(f"{x},{0.001 * x**2}\n" for x in range(8)))
    profile = road_from_spec({"profile": "measured", "file": str(path)})
    assert isinstance(profile, MeasuredRoad)
    assert profile.curvature(3.5) == pytest.approx(0.002, rel=1e-9)   # r = 1e-3 x^2 reproduced exactly


@pytest.mark.parametrize("spec, field", [
    ({"profile": "gravel"}, "profile"),
    ({"class": "A", "seed": 1}, "profile"),
    ({"profile": "iso8608", "class": "A", "seed": 1, "clas": "B"}, "clas"),
    ({"profile": "iso8608", "class": "A", "seed": 1, "amplitude": 1.0}, "amplitude"),
    ({"profile": "iso8608", "class": "A"}, "seed"),
    ({"profile": "sine", "amplitude": 0.01}, "wavelength"),
    ({"profile": "smooth", "seed": 1}, "seed"),
    ({"profile": "iso8608", "class": "J", "seed": 1}, "road_class"),
    ({"profile": "iso8608", "class": "A", "seed": 1.5}, "seed"),
    ({"profile": "iso8608", "class": "A", "seed": 1, "wavenumber_band": [0.1]}, "wavenumber_band"),
    ({"profile": "iso8608", "class": "A", "seed": 1, "components": 0}, "components"),
    ({"profile": "sine", "amplitude": -0.01, "wavelength": 5.0}, "amplitude"),
])
def test_road_from_spec_bad_input_names_field(spec, field):
    with pytest.raises(ValueError, match=field):
        road_from_spec(spec)


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("build, message", [
    (lambda: iso8608_road("Z", seed=1), r"road_class must be one of A, B, C, D, E, F, G, H .*'Z'"),
    (lambda: iso8608_road("A", seed=-1), r"seed must be >= 0, got -1"),
    (lambda: iso8608_road("A", seed=True), r"seed must be an integer"),
    (lambda: iso8608_road("A", seed=1, components=0), r"components must be >= 1, got 0"),
    (lambda: iso8608_road("A", seed=1, components=2.0), r"components must be an integer"),
    (lambda: iso8608_road("A", seed=1, wavenumber_band=(0.0, 2.0)), r"n_min\) must be positive, got 0.0 cycle/m"),
    (lambda: iso8608_road("A", seed=1, wavenumber_band=(2.0, 1.0)), r"0 < n_min < n_max, got \(2.0, 1.0\) cycle/m"),
    (lambda: iso8608_road("A", seed=1, wavenumber_band=(0.1, math.inf)), r"n_max\) must be a finite"),
    (lambda: iso8608_road("A", seed=1, frequency_jitter=1.5), r"frequency_jitter must lie in \[0.0, 1.0\]"),
    (lambda: iso8608_psd([0.1, 0.0], "A"), r"n must be finite and positive, .* cycle/m"),
    (lambda: SineRoad(-0.1, 5.0), r"amplitude must be non-negative, got -0.1 m"),
    (lambda: SineRoad(0.1, 0.0), r"wavelength must be positive, got 0.0 m"),
    (lambda: SineRoad(0.1, math.nan), r"wavelength must be a finite real number, got nan m"),
    (lambda: SpectralRoad([0.1, -0.2], [1e-3, 1e-3], [0.0, 0.0]), r"wavenumbers must be positive"),
    (lambda: SpectralRoad([0.1, 0.2], [1e-3], [0.0, 0.0]), r"amplitudes must have length 2"),
    (lambda: SpectralRoad([0.1, 0.2], [1e-3, 1e-3], [0.0, math.nan]), r"phases must be finite"),
    (lambda: SpectralRoad([], [], []), r"wavenumbers must hold at least one"),
    (lambda: MeasuredRoad([0, 1, 2, 2, 3, 4], [0] * 6), r"positions must be strictly increasing, got 2.0 m followed by 2.0 m"),
    (lambda: MeasuredRoad([0, 1, 2, 3, 4, 5], [0, 0, math.inf, 0, 0, 0]), r"elevations must be finite"),
    (lambda: MeasuredRoad([0, 1, 2, 3], [0] * 4), r"positions must hold at least 6 samples"),
    (lambda: MeasuredRoad(range(6), [0] * 6, spline_degree=4), r"spline_degree must be 3 or 5, got 4"),
    (lambda: SineRoad(0.1, 2.0).elevation([0.0, math.nan]), r"x must be finite"),
])
def test_bad_input_raises_value_error_naming_field(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_profiles_are_frozen(class_a_road):
    with pytest.raises(AttributeError):
        SineRoad(0.1, 2.0).amplitude = 0.2
    with pytest.raises(AttributeError):
        class_a_road.phases = np.zeros(2000)
    with pytest.raises(ValueError):
        class_a_road.phases[0] = 1.0            # read-only array
