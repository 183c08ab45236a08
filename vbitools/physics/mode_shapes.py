r"""Mode shapes of the bridge as the moving-observer fit sees them.

The fit of :func:`vbitools.identification.moving_observer.fit_moving_observer_modes` needs,
for every fitted mode n, the shape :math:`\phi_n(x)` and its first two
derivatives along the deck: the modal force of an axle at :math:`x_i` is
:math:`F_i\,\phi_n(x_i)`, and an observer at :math:`x(t)` sees
:math:`\phi_n\ddot q_n + 2v\,\phi_n'\dot q_n + v^2\phi_n''q_n` plus the
impulses :math:`\pm v\,\phi_n'(x_e)\,q_n` where it crosses a deck end
:math:`x_e`.

Two sources:

* a simply supported uniform span (pinned at both ends only, no damage):
  the closed form :math:`\phi_n = \sin(n\pi x/L)`, exact for the
  Euler–Bernoulli beam;
* any other bridge of :class:`vbitools.physics.bridge.BridgeModel` (fixed ends,
  spring or pinned intermediate supports, continuous spans, damage): the
  finite-element eigenvectors interpolated by the elements' own Hermite
  cubics, which is exactly the deflection shape the simulation uses, so
  :math:`\phi, \phi', \phi''` are mutually consistent (:math:`\phi,
  \phi'` continuous, :math:`\phi''` piecewise linear).

Both are scaled to :math:`\int_0^L \phi_n^2\,dx = L/2` (the sine's
normalisation): a mass-normalised eigenvector :math:`\phi_M`
(:math:`\int \bar m\,\phi_M^2 = 1`) becomes
:math:`\phi_n = \sqrt{\bar m L/2}\;\phi_M`, so the fit's gain keeps the
meaning :math:`2/(\bar m L)` of a uniform beam, whatever the supports; the
sign makes the first clearly non-zero displacement from the left positive
(as :meth:`vbitools.physics.bridge.BridgeModel.modes`).

Where the fit cannot apply the bridge is refused (:func:`bridge_mode_shapes`
raises :class:`vbitools.errors.ParameterError`): a deck end without a pinned
or fixed support (a spring support or a free overhang) moves vertically, so a
wheel's contact *displacement* jumps where it enters or leaves the deck — a
case neither the simulation (rigid approach) nor the fit's impulse terms
model.

References
----------
.. [1] R. D. Blevins, *Formulas for Natural Frequency and Mode Shape*, Van
   Nostrand Reinhold, 1979, Table 8-1 (beam mode shapes).
.. [2] J. S. Przemieniecki, *Theory of Matrix Structural Analysis*,
   McGraw-Hill, 1968, §5.6 (Hermite beam element).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from vbitools._validation import check_argument_type, check_positive
from vbitools.errors import ParameterError
from vbitools.physics.bridge import BridgeModel

__all__ = ["ModeShapes", "simply_supported_shapes", "bridge_mode_shapes", "check_deck_ends"]

# Relative tolerance (of the bridge length) for a support to stand at a deck end.
_END_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ModeShapes:
    r"""Mode shapes :math:`\phi_n(x)` of a bridge, normalised to :math:`\int_0^L\phi_n^2\,dx = L/2`.

    Build with :func:`simply_supported_shapes` or :func:`bridge_mode_shapes`.

    Parameters
    ----------
    length : float
        Deck length L, m (the shapes are zero off [0, L]).
    source : {"sine", "finite-element"}
        Closed-form sines or the finite-element eigenvectors.
    bridge : vbitools.physics.bridge.BridgeModel or None
        The finite-element model (``source == "finite-element"``).
    """

    length: float
    source: str = "sine"
    bridge: object = field(default=None, repr=False, compare=False)

    @property
    def max_mode(self) -> int | None:
        """Highest mode number available (None: unlimited, the sines)."""
        return None if self.bridge is None else int(self.bridge.n_dofs)

    def _check_mode(self, mode) -> int:
        if isinstance(mode, bool) or not isinstance(mode, numbers.Integral) or mode < 1:
            raise ParameterError(f"mode must be a positive integer (1-based mode number), got {mode!r}")
        if self.max_mode is not None and mode > self.max_mode:
            raise ParameterError(f"mode {mode} exceeds the {self.max_mode} modes of the finite-element bridge")
        return int(mode)

    def evaluate(self, mode: int, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r""":math:`\phi_n, \phi_n', \phi_n''` at positions ``x``; zero off the deck.

        Parameters
        ----------
        mode : int
            1-based mode number n (ascending frequency).
        x : array_like, shape (k,)
            Positions from the left end, m.

        Returns
        -------
        phi, dphi, ddphi : ndarray, shape (k,)
            -, 1/m, 1/m^2.
        """
        n = self._check_mode(mode)
        points = np.asarray(x, dtype=float).reshape(-1)
        on = (points >= 0.0) & (points <= self.length)
        if self.bridge is None:
            k = n * math.pi / self.length
            phi = np.where(on, np.sin(k * points), 0.0)
            return phi, np.where(on, k * np.cos(k * points), 0.0), -k * k * phi
        dofs, N, dN, d2N = self.bridge.shape_function_rows(np.where(np.isfinite(points), points, -1.0))
        vector = self._vectors[:, n - 1]
        values = np.where(dofs >= 0, vector[np.maximum(dofs, 0)], 0.0)
        return (np.sum(N * values, axis=1), np.sum(dN * values, axis=1), np.sum(d2N * values, axis=1))

    def end_slopes(self, mode: int) -> tuple[float, float]:
        r""":math:`\phi_n'(0), \phi_n'(L)`, 1/m (the deck-end impulses are :math:`\pm v\,\phi_n'(x_e)\,q_n`)."""
        n = self._check_mode(mode)
        if self.bridge is None:
            k = n * math.pi / self.length
            return k, k * math.cos(n * math.pi)
        _, slope, _ = self.evaluate(n, [0.0, self.length])
        return float(slope[0]), float(slope[1])

    def wavenumber(self, mode: int) -> float:
        r"""Effective wavenumber :math:`\kappa_n = (\int\phi_n'^2 / \int\phi_n^2)^{1/2}`, rad/m.

        :math:`n\pi/L` for the sines; a moving observer at speed v sees mode n
        spread over about :math:`f_n \pm v\kappa_n/2\pi`.
        """
        n = self._check_mode(mode)
        if self.bridge is None:
            return n * math.pi / self.length
        x = np.linspace(0.0, self.length, 64 * self.bridge.elements + 1)
        phi, dphi, _ = self.evaluate(n, x)
        return float(math.sqrt(np.trapezoid(dphi ** 2, x) / max(np.trapezoid(phi ** 2, x), 1e-300)))

    @property
    def _vectors(self) -> np.ndarray:
        """Eigenvectors over the free DOFs scaled to int phi^2 dx = L/2 (cached on the bridge's modes)."""
        cached = self.__dict__.get("_scaled")
        if cached is None:
            _, shapes = self.bridge.modes()
            # The FE shapes are M-normalised: int m phi_M^2 dx = phi^T M phi = 1; for the uniform mass of
            # the model, sqrt(m L / 2) phi_M has int phi^2 dx = L / 2, the sine's normalisation.
            cached = shapes * math.sqrt(float(self.bridge.mass_per_length) * self.length / 2.0)
            cached.setflags(write=False)
            object.__setattr__(self, "_scaled", cached)
        return cached


def simply_supported_shapes(length: float) -> ModeShapes:
    r"""The closed-form shapes :math:`\sin(n\pi x/L)` of a simply supported uniform span of ``length`` m."""

    return ModeShapes(length=check_positive("span_length", length, "m"), source="sine")


def check_deck_ends(bridge) -> None:
    """Refuse a bridge whose deck ends are not both pinned or fixed (the fit cannot model it).

    Parameters
    ----------
    bridge : vbitools.physics.bridge.BridgeModel
        The bridge as modelled.

    Raises
    ------
    vbitools.errors.ParameterError
        Naming the supports and the deck end that moves.
    """
    length = float(bridge.length)
    supports = bridge.effective_supports
    for end in (0.0, length):
        held = [s for s in supports if math.isclose(float(s.position), end, abs_tol=_END_TOLERANCE * length)
                and s.kind in ("pinned", "fixed")]
        if not held:
            listed = ", ".join(f"{s.kind} at {float(s.position):g} m"
                               for s in sorted(supports, key=lambda s: float(s.position)))
            raise ParameterError(
                f"the moving-observer identification needs both deck ends pinned or fixed; bridge.supports "
                f"({listed}) leaves the end at {end:g} m free to move vertically, so a wheel's contact "
                f"displacement jumps where it enters or leaves the deck, which neither the fit nor the "
                f"simulation models: support that end, or use the raw spectral peaks of the residual "
                f"(identification 'raw_peaks_hz')")


def bridge_mode_shapes(bridge) -> ModeShapes:
    r"""The mode shapes of ``bridge`` for the moving-observer fit.

    The closed-form sines where they are exact (pinned at both ends and
    nowhere else, no damage: the uniform simply supported Euler–Bernoulli
    span; temperature scales EI uniformly and keeps them), otherwise the
    finite-element eigenvectors with Hermite interpolation (module notes).

    Parameters
    ----------
    bridge : vbitools.physics.bridge.BridgeModel
        The bridge as modelled.

    Returns
    -------
    ModeShapes

    Raises
    ------
    vbitools.errors.ParameterError
        A deck end that is not pinned or fixed (:func:`check_deck_ends`).
    """

    check_argument_type("bridge", bridge, BridgeModel, "a vbitools.physics.bridge.BridgeModel")
    check_deck_ends(bridge)
    length = float(bridge.length)
    supports = bridge.effective_supports
    simple = (len(supports) == 2 and all(s.kind == "pinned" for s in supports)
              and not any(zone.stiffness_loss > 0.0 for zone in bridge.damage))
    if simple:
        return simply_supported_shapes(length)
    return ModeShapes(length=length, source="finite-element", bridge=bridge)
