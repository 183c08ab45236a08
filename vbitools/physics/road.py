"""Road profiles: ISO 8608 random roughness, sine, measured and smooth roads.

Every profile gives the elevation :math:`r(x)` (m, positive upward), the
slope :math:`r'(x)` and the curvature :math:`r''(x)` (1/m) at positions
``x`` measured from the bridge's left support (m; negative before the
bridge).  The derivatives are exact: analytic for the cosine sum and the
sine, the spline's own derivatives for measured data.  No finite
differences are used anywhere.

The random roughness follows ISO 8608:2016: the one-sided displacement PSD

.. math::

    G_d(n) = G_d(n_0) \\left(\\frac{n}{n_0}\\right)^{-w},
    \\qquad n_0 = 0.1\\ \\text{cycle/m},\\ w = 2,

with the class geometric means :data:`ISO8608_CLASSES`.  A sample is drawn
with the spectral representation method (Shinozuka & Deodatis 1991),

.. math::

    r(x) = \\sum_{i=1}^{N} a_i \\cos(2\\pi n_i x + \\varphi_i),
    \\qquad a_i = \\sqrt{2 G_d(n_i)\\,\\Delta n},

with phases :math:`\\varphi_i` uniform in :math:`[0, 2\\pi)`.

References
----------
.. [1] ISO 8608:2016, Mechanical vibration -- Road surface profiles --
   Reporting of measured data.  International Organization for
   Standardization, Geneva, 2016.
.. [2] M. Shinozuka and G. Deodatis, "Simulation of stochastic processes by
   spectral representation", Applied Mechanics Reviews 44(4), 191-204, 1991.
.. [3] C. J. Dodds and J. D. Robson, "The description of road surface
   roughness", Journal of Sound and Vibration 31(2), 175-183, 1973.
"""

from __future__ import annotations

import abc
import math
import numbers
import os
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

import numpy as np

from vbitools._io import load_arrays
from vbitools._validation import (
    as_float_array,
    check_choice,
    check_finite,
    check_in_range,
    check_memory,
    check_nonnegative,
    check_positive,
)
from vbitools.errors import DataFileError, ParameterError, ScenarioError

__all__ = [
    "ISO8608_CLASSES",
    "ISO8608_REFERENCE_WAVENUMBER",
    "ISO8608_WAVINESS",
    "DEFAULT_WAVENUMBER_BAND",
    "iso8608_psd",
    "RoadProfile",
    "SmoothRoad",
    "SineRoad",
    "SpectralRoad",
    "MeasuredRoad",
    "iso8608_road",
    "road_from_spec",
    "UndersampledRoadWarning",
    "highest_wavenumber",
    "warn_if_undersampled",
]

#: ISO 8608:2016 road classes: class letter -> geometric mean of the class,
#: :math:`G_d(n_0)` in m^3 at :math:`n_0 = 0.1` cycle/m.  Consecutive
#: classes differ by a factor 4 (read-only mapping).
ISO8608_CLASSES: Mapping[str, float] = MappingProxyType({
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
})

#: Reference spatial frequency :math:`n_0` of ISO 8608, cycle/m.
ISO8608_REFERENCE_WAVENUMBER = 0.1

#: Waviness :math:`w` of the ISO 8608 fitted PSD (dimensionless).
ISO8608_WAVINESS = 2.0

#: Default spatial-frequency band of :func:`iso8608_road`, cycle/m.
DEFAULT_WAVENUMBER_BAND = (0.011, 2.83)

# Number of complex matrix entries processed at once when evaluating a
# cosine sum; bounds the working memory (about 16 MB per 1e6 entries).
_CHUNK_ENTRIES = 1_000_000
#: Peak memory of a spectral road per cosine component, bytes: the frequencies,
#: amplitudes and phases with their checked copies and the complex coefficient
#: tables of the factorised sum (about 30 float64 numbers per component).
ROAD_BYTES_PER_COMPONENT = 256
#: Most cosine components of an ISO 8608 road: the profile repeats after
#: ``components / (nmax - nmin)`` metres, 350 km for the default band.
MAX_COMPONENTS = 1_000_000


# ---------------------------------------------------------------------------
# ISO 8608 PSD
# ---------------------------------------------------------------------------

def iso8608_psd(n, road_class: str) -> np.ndarray:
    """One-sided ISO 8608 displacement PSD of a road class.

    .. math::

        G_d(n) = G_d(n_0) \\left(\\frac{n}{n_0}\\right)^{-2},
        \\qquad n_0 = 0.1\\ \\text{cycle/m}

    Parameters
    ----------
    n : array_like
        Spatial frequencies, cycle/m, each finite and > 0; any shape.
    road_class : str
        ISO 8608 class letter ``"A"`` ... ``"H"`` (lower case accepted).

    Returns
    -------
    ndarray
        :math:`G_d(n)`, m^3 (= m^2 per cycle/m), the shape of ``n``.

    References
    ----------
    .. [1] ISO 8608:2016, Mechanical vibration -- Road surface profiles --
       Reporting of measured data, Table 1 and Eq. (8).
    """
    reference_psd = ISO8608_CLASSES[_check_road_class(road_class)]
    wavenumbers = _check_positive_array("n", n, "cycle/m")
    return reference_psd * (wavenumbers / ISO8608_REFERENCE_WAVENUMBER) ** (-ISO8608_WAVINESS)


# ---------------------------------------------------------------------------
# Profiles
# ---------------------------------------------------------------------------

class RoadProfile(abc.ABC):
    """A road profile: elevation, slope and curvature along the road.

    Subclasses are frozen dataclasses and implement :meth:`_derivatives`.
    All public methods take positions of any array shape (m, measured from
    the bridge's left support) and return arrays of that shape.
    """

    def elevation(self, x) -> np.ndarray:
        """Road elevation :math:`r(x)`.

        Parameters
        ----------
        x : array_like
            Positions along the road, m; any shape, finite.

        Returns
        -------
        ndarray
            :math:`r(x)`, m, positive upward; the shape of ``x``.
        """
        positions, shape = _flatten_positions(x)
        return self._derivatives(positions, (0,))[0].reshape(shape)

    def slope(self, x) -> np.ndarray:
        """Road slope :math:`r'(x) = dr/dx`.

        Parameters
        ----------
        x : array_like
            Positions along the road, m; any shape, finite.

        Returns
        -------
        ndarray
            :math:`r'(x)`, dimensionless (m/m); the shape of ``x``.
        """
        positions, shape = _flatten_positions(x)
        return self._derivatives(positions, (1,))[0].reshape(shape)

    def curvature(self, x) -> np.ndarray:
        """Second derivative of the road, :math:`r''(x) = d^2r/dx^2`.

        Parameters
        ----------
        x : array_like
            Positions along the road, m; any shape, finite.

        Returns
        -------
        ndarray
            :math:`r''(x)`, 1/m; the shape of ``x``.
        """
        positions, shape = _flatten_positions(x)
        return self._derivatives(positions, (2,))[0].reshape(shape)

    def evaluate(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Elevation, slope and curvature in one pass.

        Cheaper than three separate calls: the trigonometric (or spline
        basis) work is shared.  A vehicle at speed :math:`v` sees
        :math:`\\dot r = v r'` and :math:`\\ddot r = v^2 r''` (constant
        speed).

        Parameters
        ----------
        x : array_like
            Positions along the road, m; any shape, finite.

        Returns
        -------
        elevation : ndarray
            :math:`r(x)`, m.
        slope : ndarray
            :math:`r'(x)`, dimensionless.
        curvature : ndarray
            :math:`r''(x)`, 1/m.
        """
        positions, shape = _flatten_positions(x)
        elevation, slope, curvature = self._derivatives(positions, (0, 1, 2))
        return elevation.reshape(shape), slope.reshape(shape), curvature.reshape(shape)

    @abc.abstractmethod
    def _derivatives(self, x: np.ndarray, orders: tuple[int, ...]) -> list[np.ndarray]:
        """Derivatives of the given orders (0, 1, 2) at the 1-D finite positions ``x``, m."""


@dataclass(frozen=True)
class SmoothRoad(RoadProfile):
    """A perfectly smooth road: :math:`r = r' = r'' = 0`."""

    def _derivatives(self, x, orders):
        return [np.zeros_like(x) for _ in orders]


@dataclass(frozen=True)
class SineRoad(RoadProfile):
    """A sinusoidal road.

    .. math::

        r(x) = A \\sin(2\\pi x / \\lambda),\\quad
        r'(x) = A \\tfrac{2\\pi}{\\lambda} \\cos(2\\pi x / \\lambda),\\quad
        r''(x) = -A \\left(\\tfrac{2\\pi}{\\lambda}\\right)^2 \\sin(2\\pi x / \\lambda)

    with :math:`x` from the bridge's left support (negative before it).

    Parameters
    ----------
    amplitude : float
        :math:`A`, m, >= 0.
    wavelength : float
        :math:`\\lambda`, m, > 0.
    """

    amplitude: float
    wavelength: float

    def __post_init__(self):
        object.__setattr__(self, "amplitude", check_nonnegative("amplitude", self.amplitude, "m"))
        object.__setattr__(self, "wavelength", check_positive("wavelength", self.wavelength, "m"))

    def _derivatives(self, x, orders):
        wavenumber = 2.0 * math.pi / self.wavelength  # rad/m
        angle = wavenumber * x
        sine = np.sin(angle) if (0 in orders or 2 in orders) else None
        results = []
        for order in orders:
            if order == 0:
                results.append(self.amplitude * sine)
            elif order == 1:
                results.append(self.amplitude * wavenumber * np.cos(angle))
            else:
                results.append(-self.amplitude * wavenumber**2 * sine)
        return results


@dataclass(frozen=True, eq=False)
class SpectralRoad(RoadProfile):
    """A road given as a finite sum of cosines (spectral representation).

    .. math::

        r(x)   &= \\sum_i a_i \\cos(2\\pi n_i x + \\varphi_i) \\\\
        r'(x)  &= -\\sum_i 2\\pi n_i\\, a_i \\sin(2\\pi n_i x + \\varphi_i) \\\\
        r''(x) &= -\\sum_i (2\\pi n_i)^2 a_i \\cos(2\\pi n_i x + \\varphi_i)

    The derivatives are those of the sum itself, exact to round-off.

    Evaluation is vectorised and memory-bounded: positions are processed in
    chunks of about 1e6 matrix entries.  When the spatial frequencies are
    equally spaced (as from :func:`iso8608_road` without jitter) the
    evaluation factorises :math:`e^{i 2\\pi n_i x}` into two short tables
    of complex exponentials, :math:`n_{jB+k} = n_{jB} + k\\,\\Delta n`, and
    sums with a matrix product: about :math:`2\\sqrt N` instead of
    :math:`2N` transcendental evaluations per position.  The result equals
    the direct sum to round-off (relative differences ~1e-12 for
    :math:`|x|` up to a few km).  Otherwise the direct sum is used.

    Parameters
    ----------
    wavenumbers : array_like
        Spatial frequencies :math:`n_i`, cycle/m, 1-D, each > 0.
    amplitudes : array_like
        Amplitudes :math:`a_i`, m, same length, each >= 0.
    phases : array_like
        Phase angles :math:`\\varphi_i`, rad, same length, finite.

    References
    ----------
    .. [1] M. Shinozuka and G. Deodatis, "Simulation of stochastic processes
       by spectral representation", Applied Mechanics Reviews 44(4),
       191-204, 1991, Eq. (45).
    """

    wavenumbers: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray

    def __post_init__(self):
        wavenumbers = as_float_array("wavenumbers", self.wavenumbers, "cycle/m", positive=True)
        if wavenumbers.size == 0:
            raise ParameterError("wavenumbers must hold at least one spatial frequency, got [] cycle/m")
        count = wavenumbers.shape[0]
        amplitudes = as_float_array("amplitudes", self.amplitudes, "m", length=count, nonnegative=True)
        phases = as_float_array("phases", self.phases, "rad", length=count)
        object.__setattr__(self, "wavenumbers", wavenumbers)
        object.__setattr__(self, "amplitudes", amplitudes)
        object.__setattr__(self, "phases", phases)

    @property
    def components(self) -> int:
        """Number of cosine components :math:`N`."""
        return int(self.wavenumbers.shape[0])

    @property
    def variance(self) -> float:
        """Ensemble variance of the profile, :math:`\\sum_i a_i^2/2`, m^2."""
        return float(0.5 * np.sum(self.amplitudes**2))

    # -- evaluation -------------------------------------------------------

    def _derivatives(self, x, orders):
        plan = self._factorised_plan
        if plan is None:
            return _direct_cosine_sum(x, self.wavenumbers, self.amplitudes, self.phases, orders)
        return _factorised_cosine_sum(x, plan, orders)

    @cached_property
    def _factorised_plan(self):
        """Coefficient tables for equally spaced frequencies, or None."""
        return _factorised_plan(self.wavenumbers, self.amplitudes, self.phases)


@dataclass(frozen=True, eq=False)
class MeasuredRoad(RoadProfile):
    """A road from measured elevation samples, interpolated by a spline.

    An interpolating B-spline of degree ``spline_degree`` (default 5,
    :func:`scipy.interpolate.make_interp_spline`) passes through the
    samples; slope and curvature are the spline's own derivatives.  A
    quintic spline has a continuous curvature and a continuous third
    derivative (it is :math:`C^4`); a cubic one (degree 3) has a continuous,
    piecewise-linear curvature.

    Outside ``[positions[0], positions[-1]]`` evaluation raises
    :class:`ValueError`: extrapolating roughness has no basis in the data.

    Parameters
    ----------
    positions : array_like
        Sample positions, m, 1-D, finite, strictly increasing, at least
        ``spline_degree + 1`` of them.
    elevations : array_like
        Measured elevations :math:`r`, m, same length, finite.
    spline_degree : int
        Spline degree, 3 or 5.
    """

    positions: np.ndarray
    elevations: np.ndarray
    spline_degree: int = 5

    def __post_init__(self):
        if isinstance(self.spline_degree, bool) or self.spline_degree not in (3, 5):
            raise ParameterError(f"spline_degree must be 3 or 5, got {self.spline_degree!r}")
        positions = as_float_array("positions", self.positions, "m")
        if positions.shape[0] < self.spline_degree + 1:
            raise ParameterError(
                f"positions must hold at least {self.spline_degree + 1} samples for a degree-"
                f"{self.spline_degree} spline, got {positions.shape[0]}"
            )
        steps = np.diff(positions)
        if np.any(steps <= 0.0):
            first = int(np.argmax(steps <= 0.0))
            raise ParameterError(
                "positions must be strictly increasing, got "
                f"{float(positions[first])!r} m followed by {float(positions[first + 1])!r} m at index {first + 1}"
            )
        elevations = as_float_array("elevations", self.elevations, "m", length=positions.shape[0])
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "elevations", elevations)

    @classmethod
    def from_file(cls, path: str | os.PathLike, *, spline_degree: int = 5) -> "MeasuredRoad":
        """Read a measured road from a two-column text or CSV file, or from an NPZ / MAT file.

        Text: columns position x (m), elevation r (m), separated by commas,
        semicolons, tabs or spaces.  Lines starting with ``#`` and a single
        non-numeric header line are skipped.  ``.npz`` and ``.mat``: the
        arrays ``x`` (m) and ``elevation`` (m), as ``vbitools road --out``
        writes them (other arrays, such as its ``slope`` and ``curvature``,
        are ignored: the spline gives its own).

        Parameters
        ----------
        path : str or path-like
            The file.
        spline_degree : int
            Spline degree, 3 or 5.

        Returns
        -------
        MeasuredRoad
        """
        if os.fspath(path).lower().endswith((".npz", ".mat")):

            arrays = load_arrays(path, name="road file")
            missing = [key for key in ("x", "elevation") if key not in arrays]
            if missing:
                raise DataFileError(f"file {os.fspath(path)!r} has no array {' or '.join(map(repr, missing))} "
                                    f"(a road file holds x in m and elevation in m, as `vbitools road --out` "
                                    f"writes; it has {', '.join(sorted(arrays))})")
            positions, elevations = (np.ravel(arrays[key]) for key in ("x", "elevation"))
            if positions.size != elevations.size:
                raise DataFileError(f"file {os.fspath(path)!r}: x has {positions.size} samples but elevation "
                                    f"{elevations.size}")
            return cls(positions, elevations, spline_degree=spline_degree)
        rows = []
        header_seen = False
        with open(path, encoding="utf-8") as stream:
            for line_number, line in enumerate(stream, start=1):
                text = line.split("#", 1)[0].strip()
                if not text:
                    continue
                fields = [item for item in re.split(r"[,;\s]+", text) if item]
                try:
                    values = [float(item) for item in fields]
                except ValueError:
                    if rows or header_seen:
                        raise DataFileError(
                            f"file {os.fspath(path)!r} line {line_number}: expected two numbers "
                            f"(x m, r m), got {text!r}"
                        ) from None
                    header_seen = True
                    continue
                if len(values) != 2:
                    raise DataFileError(
                        f"file {os.fspath(path)!r} line {line_number}: expected two columns "
                        f"(x m, r m), got {len(values)}"
                    )
                rows.append(values)
        if not rows:
            raise DataFileError(f"file {os.fspath(path)!r} holds no (x m, r m) samples")
        data = np.array(rows)
        return cls(data[:, 0], data[:, 1], spline_degree=spline_degree)

    @cached_property
    def _spline(self):
        from scipy.interpolate import make_interp_spline

        return make_interp_spline(self.positions, self.elevations, k=self.spline_degree)

    def _derivatives(self, x, orders):
        if x.size:
            low, high = float(np.min(x)), float(np.max(x))
            first, last = float(self.positions[0]), float(self.positions[-1])
            if low < first or high > last:
                outside = low if low < first else high
                raise ParameterError(
                    f"x must lie within the measured range [{first!r}, {last!r}] m, got {outside!r} m"
                )
        spline = self._spline
        return [spline(x, nu=order, extrapolate=False) for order in orders]


# ---------------------------------------------------------------------------
# ISO 8608 sample
# ---------------------------------------------------------------------------

def iso8608_road(road_class: str, *, seed: int,
                 wavenumber_band: tuple[float, float] = DEFAULT_WAVENUMBER_BAND,
                 components: int = 2000,
                 frequency_jitter: float = 0.0) -> SpectralRoad:
    """Random ISO 8608 road sample by the spectral representation method.

    The band :math:`[n_{min}, n_{max}]` is cut into ``components`` equal
    bins of width :math:`\\Delta n = (n_{max} - n_{min})/N`; component
    :math:`i` sits at the bin midpoint
    :math:`n_i = n_{min} + (i + 1/2)\\Delta n` and has

    .. math::

        a_i = \\sqrt{2\\, G_d(n_i)\\, \\Delta n}, \\qquad
        \\varphi_i \\sim U[0, 2\\pi),

    so that the variance :math:`\\sum_i a_i^2/2` approximates
    :math:`\\int G_d\\,dn = G_d(n_0) n_0^2 (1/n_{min} - 1/n_{max})`.

    With midpoint frequencies the profile repeats with period
    :math:`1/\\Delta n` up to a common phase shift of all components
    (:math:`r(x + 1/\\Delta n)` is :math:`r(x)` with every phase advanced by
    :math:`2\\pi(n_{min}/\\Delta n + 1/2)`): about 709 m for the defaults.
    ``frequency_jitter`` > 0 moves each :math:`n_i` by
    :math:`\\delta_i \\sim U[-\\tfrac12, \\tfrac12)\\,\\cdot`
    ``frequency_jitter`` :math:`\\cdot\\,\\Delta n` inside its bin
    (Shinozuka & Deodatis 1991, Sec. 5.4), which removes the repetition at
    the price of slower evaluation (no factorisation; see
    :class:`SpectralRoad`).

    Random numbers: ``numpy.random.default_rng(seed)``; the phases are drawn
    first (``components`` values), then the jitter if requested, so the
    same seed gives the same phases with or without jitter.

    Parameters
    ----------
    road_class : str
        ISO 8608 class letter ``"A"`` ... ``"H"``.
    seed : int
        Seed of the random phases, >= 0.
    wavenumber_band : tuple of float
        :math:`(n_{min}, n_{max})`, cycle/m, with
        :math:`0 < n_{min} < n_{max}`.
    components : int
        Number of cosines :math:`N`, >= 1.
    frequency_jitter : float
        Random offset of each frequency inside its bin as a fraction of the
        bin width, in [0, 1]; 0 (default) keeps the midpoints.

    Returns
    -------
    SpectralRoad

    References
    ----------
    .. [1] ISO 8608:2016, Mechanical vibration -- Road surface profiles --
       Reporting of measured data.
    .. [2] M. Shinozuka and G. Deodatis, "Simulation of stochastic processes
       by spectral representation", Applied Mechanics Reviews 44(4),
       191-204, 1991.
    .. [3] C. J. Dodds and J. D. Robson, "The description of road surface
       roughness", Journal of Sound and Vibration 31(2), 175-183, 1973.
    """
    road_class = _check_road_class(road_class)
    seed = _check_integer("seed", seed, minimum=0)
    components = _check_integer("components", components, minimum=1)
    low, high = _check_band(wavenumber_band)
    if components > MAX_COMPONENTS:
        raise ParameterError(f"components must be at most {MAX_COMPONENTS:,}, got {components:,} (with "
                             f"{MAX_COMPONENTS:,} the profile repeats only after "
                             f"{MAX_COMPONENTS / (high - low) / 1e3:,.0f} km)")
    check_memory(ROAD_BYTES_PER_COMPONENT * components, what=f"road components = {components:,}",
                 remedy="use fewer components (the default 2000 resolves the ISO 8608 spectrum)")
    frequency_jitter = check_in_range("frequency_jitter", frequency_jitter, 0.0, 1.0,
                                      "(fraction of the bin width)")

    spacing = (high - low) / components
    wavenumbers = low + (np.arange(components) + 0.5) * spacing
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=components)
    if frequency_jitter > 0.0:
        wavenumbers = wavenumbers + frequency_jitter * spacing * rng.uniform(-0.5, 0.5, size=components)
    amplitudes = np.sqrt(2.0 * iso8608_psd(wavenumbers, road_class) * spacing)
    return SpectralRoad(wavenumbers, amplitudes, phases)


# ---------------------------------------------------------------------------
# Sampling checks
# ---------------------------------------------------------------------------


class UndersampledRoadWarning(UserWarning):
    """A road profile is sampled, or excites the vehicle, above the Nyquist limit of the sampling."""


def highest_wavenumber(profile: RoadProfile) -> float | None:
    """The highest spatial frequency in a profile, cycle/m (None if it has no sharp limit).

    Parameters
    ----------
    profile : RoadProfile
        ``SmoothRoad`` gives 0, ``SineRoad`` :math:`1/\\lambda`,
        ``SpectralRoad`` (ISO 8608) its largest :math:`n_i` with a non-zero
        amplitude; ``MeasuredRoad`` gives None (a spline through the data).

    Returns
    -------
    float or None
    """
    if isinstance(profile, SmoothRoad):
        return 0.0
    if isinstance(profile, SineRoad):
        return 0.0 if profile.amplitude == 0.0 else 1.0 / profile.wavelength
    if isinstance(profile, SpectralRoad):
        present = np.asarray(profile.wavenumbers)[np.asarray(profile.amplitudes) != 0.0]
        return float(np.max(np.abs(present))) if present.size else 0.0
    return None


def warn_if_undersampled(profile: RoadProfile, spacing: float, *, stacklevel: int = 2) -> bool:
    """Warn (:class:`UndersampledRoadWarning`) if ``spacing`` is above half the shortest wavelength.

    Sampling at spacing :math:`\\Delta x` resolves wavenumbers up to the
    Nyquist wavenumber :math:`n_N = 1/(2\\Delta x)`; a profile with content
    above it aliases onto longer wavelengths in the samples.

    Parameters
    ----------
    profile : RoadProfile
        The road.
    spacing : float
        Sample spacing, m (> 0).
    stacklevel : int
        Passed to :func:`warnings.warn`.

    Returns
    -------
    bool
        True if it warned.
    """
    spacing = check_positive("spacing", spacing, "m")
    highest = highest_wavenumber(profile)
    nyquist = 0.5 / spacing
    if highest is None or highest <= nyquist * (1.0 + 1e-12):
        return False
    warnings.warn(f"the road's shortest wavelength {1.0 / highest:.4g} m (wavenumber {highest:.4g} cycle/m) is "
                  f"sampled every {spacing:.4g} m, below its Nyquist rate (Nyquist wavenumber {nyquist:.4g} "
                  f"cycle/m): the samples alias it onto a longer wavelength; use a spacing <= "
                  f"{0.5 / highest:.4g} m, or a lower upper wavenumber", UndersampledRoadWarning,
                  stacklevel=stacklevel + 1)
    return True


# ---------------------------------------------------------------------------
# Factory
# ---------------------------------------------------------------------------

_SPEC_KEYS = {
    "smooth": ({"profile"}, set()),
    "sine": ({"profile", "amplitude", "wavelength"}, set()),
    "iso8608": ({"profile", "class", "seed"}, {"wavenumber_band", "components", "frequency_jitter"}),
    "measured": ({"profile", "file"}, {"spline_degree"}),
}


def road_from_spec(spec: Mapping | str, /, **params) -> RoadProfile:
    """Build a road profile from a scenario's ``[road]`` table.

    Either a mapping, ``road_from_spec({"profile": "iso8608", "class": "A",
    "seed": 1})``, or the profile name and keywords,
    ``road_from_spec("sine", amplitude=0.01, wavelength=5.0)``; because
    ``class`` is a Python keyword, ``road_class`` is accepted for it.

    Keys by profile:

    ``smooth``
        none.
    ``sine``
        ``amplitude`` (m), ``wavelength`` (m); see :class:`SineRoad`.
    ``iso8608``
        ``class`` (letter A-H), ``seed`` (int); optional
        ``wavenumber_band`` (two numbers, cycle/m), ``components`` (int),
        ``frequency_jitter`` (fraction); see :func:`iso8608_road`.
    ``measured``
        ``file`` (path of a two-column x m, r m text file); optional
        ``spline_degree`` (3 or 5); see :meth:`MeasuredRoad.from_file`.

    Parameters
    ----------
    spec : Mapping or str
        The table (with a ``"profile"`` key), or the profile name.
    **params
        The other keys when ``spec`` is a name (or extra keys merged into
        the mapping).

    Returns
    -------
    RoadProfile

    Raises
    ------
    ValueError
        Unknown profile, unknown or missing key, or a bad value.
    """
    if isinstance(spec, str):
        table = {"profile": spec}
    elif isinstance(spec, Mapping):
        table = dict(spec)
    else:
        raise ScenarioError(f"spec must be a mapping or a profile name, got {spec!r}")
    for key, value in params.items():
        if key in table:
            raise ScenarioError(f"road key {key!r} given twice")
        table[key] = value
    if "road_class" in table:
        if "class" in table:
            raise ScenarioError("road key 'class' given twice (as 'class' and 'road_class')")
        table["class"] = table.pop("road_class")
    if "profile" not in table:
        raise ScenarioError(f"road spec must name a profile ({' | '.join(_SPEC_KEYS)}), got keys {sorted(table)}")
    profile = check_choice("profile", table["profile"], tuple(_SPEC_KEYS))
    required, optional = _SPEC_KEYS[profile]
    for key in table:
        if key not in required | optional:
            allowed = ", ".join(sorted((required | optional) - {"profile"})) or "none"
            raise ScenarioError(f"unknown road key {key!r} for profile {profile!r} (allowed: {allowed})")
    missing = sorted(required - set(table))
    if missing:
        raise ScenarioError(f"road profile {profile!r} needs key(s) {', '.join(map(repr, missing))}")

    if profile == "smooth":
        return SmoothRoad()
    if profile == "sine":
        return SineRoad(table["amplitude"], table["wavelength"])
    if profile == "iso8608":
        options = {key: table[key] for key in optional if key in table}
        return iso8608_road(table["class"], seed=table["seed"], **options)
    return MeasuredRoad.from_file(table["file"], spline_degree=table.get("spline_degree", 5))


# ---------------------------------------------------------------------------
# Private helpers
# ---------------------------------------------------------------------------

def _check_road_class(road_class) -> str:
    letter = road_class.upper() if isinstance(road_class, str) else road_class
    if letter not in ISO8608_CLASSES:
        raise ParameterError(f"road_class must be one of {', '.join(ISO8608_CLASSES)} (ISO 8608); got {road_class!r}")
    return letter


def _check_integer(name: str, value, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ParameterError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def _check_band(band) -> tuple[float, float]:
    try:
        low, high = band
    except (TypeError, ValueError):
        raise ParameterError(f"wavenumber_band must be two numbers (n_min, n_max), got {band!r} cycle/m") from None
    low = check_positive("wavenumber_band[0] (n_min)", low, "cycle/m")
    high = check_finite("wavenumber_band[1] (n_max)", high, "cycle/m")
    if not high > low:
        raise ParameterError(f"wavenumber_band must satisfy 0 < n_min < n_max, got {tuple(band)!r} cycle/m")
    return low, high


def _check_positive_array(name: str, value, unit: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be real numbers, got {value!r} {unit}") from None
    if not np.all(np.isfinite(array)) or np.any(array <= 0.0):
        raise ParameterError(f"{name} must be finite and positive, got {value!r} {unit}")
    return array


def _flatten_positions(x) -> tuple[np.ndarray, tuple[int, ...]]:
    try:
        array = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"x must be real numbers, got {x!r} m") from None
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"x must be finite, got {x!r} m")
    return array.reshape(-1), array.shape


def _direct_cosine_sum(x, wavenumbers, amplitudes, phases, orders):
    """Direct sum over all components, chunked over x."""
    angular = 2.0 * math.pi * wavenumbers  # rad/m
    weights = {0: amplitudes, 1: -angular * amplitudes, 2: -angular**2 * amplitudes}
    results = [np.empty_like(x) for _ in orders]
    chunk = max(1, _CHUNK_ENTRIES // wavenumbers.shape[0])
    for start in range(0, x.shape[0], chunk):
        stop = start + chunk
        angle = np.multiply.outer(x[start:stop], angular)
        angle += phases
        cosine = np.cos(angle) if (0 in orders or 2 in orders) else None
        sine = np.sin(angle) if 1 in orders else None
        for result, order in zip(results, orders):
            result[start:stop] = (sine if order == 1 else cosine) @ weights[order]
    return results


@dataclass(frozen=True)
class _FactorisedPlan:
    r"""Tables for the factorised sum over equally spaced frequencies.

    Component ``jB + k`` (``0 <= k < B``) has frequency ``N_j + k dn`` with
    ``N_j = n_0 + j B dn``, so

    .. math::

        e^{i 2\pi n_{jB+k} x} = e^{i 2\pi N_j x}\, e^{i 2\pi k\,dn\,x}

    and, with ``c = a e^{i phi} (i 2 pi n)^order`` (zero for padding),

    .. math::

        r^{(order)}(x) = \mathrm{Re} \sum_j e^{i 2\pi N_j x}
                         \sum_k c_{jB+k}\, e^{i 2\pi k\,dn\,x}.

    The inner sums over k for all j and orders are one complex GEMM.
    """

    spacing: float                  # dn, cycle/m
    block_size: int                 # B
    first_wavenumber: float         # n_0, cycle/m
    blocks: int                     # J
    matrices: dict                  # orders tuple -> (len(orders) J, B) complex coefficients


def _factorised_plan(wavenumbers, amplitudes, phases):
    count = wavenumbers.shape[0]
    if count < 2:
        return None
    spacing = (wavenumbers[-1] - wavenumbers[0]) / (count - 1)
    regular = wavenumbers[0] + spacing * np.arange(count)
    # Use the factorisation only if it reproduces the given frequencies to a
    # few ulp: then its phase error is of the order of the direct sum's own
    # round-off in 2 pi n x.
    if spacing <= 0.0 or np.max(np.abs(regular - wavenumbers)) > 8.0 * np.finfo(float).eps * wavenumbers.max():
        return None
    block_size = int(math.ceil(math.sqrt(count)))
    blocks = -(-count // block_size)
    padded = block_size * blocks
    complex_amplitude = np.zeros(padded, dtype=complex)
    complex_amplitude[:count] = amplitudes * np.exp(1j * phases)
    angular = np.zeros(padded)
    angular[:count] = 2.0 * math.pi * regular
    # (J, B) coefficient table per derivative order: c (i 2 pi n)^order.
    tables = [(complex_amplitude * (1j * angular) ** order).reshape(blocks, block_size)
              for order in range(3)]
    matrices = {orders: np.ascontiguousarray(np.concatenate([tables[order] for order in orders]))
                for orders in ((0,), (1,), (2,), (0, 1, 2))}
    return _FactorisedPlan(
        spacing=float(spacing),
        block_size=block_size,
        first_wavenumber=float(wavenumbers[0]),
        blocks=blocks,
        matrices=matrices,
    )


def _factorised_cosine_sum(x, plan: _FactorisedPlan, orders):
    """Equally spaced frequencies: two short phasor tables and one GEMM per chunk."""
    block_size, blocks = plan.block_size, plan.blocks
    matrix = plan.matrices[orders]                  # (count J, B)
    count = len(orders)
    results = np.empty((count, x.shape[0]))
    per_point = block_size + (2 * count + 1) * blocks
    chunk = max(1, _CHUNK_ENTRIES // per_point)
    two_pi = 2.0 * math.pi
    for start in range(0, x.shape[0], chunk):
        positions = x[start:start + chunk]
        # e^{i 2 pi k dn x}, k < B, and e^{i 2 pi (n_0 + j B dn) x}, j < J: (B, m), (J, m)
        inner = _phasor_powers(_unit_phasors(two_pi * plan.spacing * positions), block_size)
        outer = _phasor_powers(_unit_phasors(two_pi * plan.spacing * block_size * positions), blocks,
                               first=_unit_phasors(two_pi * plan.first_wavenumber * positions))
        sums = (matrix @ inner).reshape(count, blocks, positions.shape[0])
        results[:, start:start + chunk] = np.einsum("tjm,jm->tm", sums, outer).real
    return list(results)


def _unit_phasors(angle: np.ndarray) -> np.ndarray:
    """exp(i angle) from real cos and sin (faster than complex exp)."""
    phasors = np.empty(angle.shape, dtype=complex)
    np.cos(angle, out=phasors.real)
    np.sin(angle, out=phasors.imag)
    return phasors


def _phasor_powers(step: np.ndarray, count: int, *, first: np.ndarray | None = None) -> np.ndarray:
    """Rows ``first * step**k`` for k < count, shape (count, m), by doubling.

    Row k takes about log2(k) complex products, so its relative error is a
    few ulp -- below the round-off of evaluating cos(2 pi n x) directly.
    """
    table = np.empty((count, step.shape[0]), dtype=complex)
    table[0] = 1.0 if first is None else first
    filled, power = 1, step            # power = step**filled
    while filled < count:
        stop = min(2 * filled, count)
        np.multiply(table[:stop - filled], power, out=table[filled:stop])
        filled = stop
        power = power * power
    return table
