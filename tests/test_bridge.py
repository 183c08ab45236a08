"""Tests of vbitools.physics.bridge against closed-form beam solutions.

Closed forms used (sources in each test):
- Simply supported beam: f_n = n^2 pi / (2 L^2) sqrt(EI/m)  (Blevins 1979, Table 8-1).
- Clamped-pinned / clamped-clamped beams: f = (beta L)^2 / (2 pi L^2) sqrt(EI/m), with
  beta L = 3.926602 (tan bL = tanh bL) and 4.730041 (cos bL cosh bL = 1)  (Blevins, Table 8-1).
- Static deflections of a simply supported beam under a point load (Roark's Formulas for
  Stress and Strain, 7th ed., Table 8.1 case 1e).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.optimize

from vbitools.physics.bridge import BridgeModel, Support

# The paper's bridge (Section 4): L = 30 m, 36 t/m, EI = 205 GN m^2, zeta = 2 %.
LENGTH = 30.0
MASS = 36e3
EI = 205e9


def paper_bridge(**changes) -> BridgeModel:
    return BridgeModel(length=LENGTH, mass_per_length=MASS, flexural_rigidity=EI, **changes)


def beam_frequency(beta_l: float, length: float = LENGTH) -> float:
    """Euler-Bernoulli frequency in Hz for a given beta*L (Blevins 1979, Table 8-1)."""
    return beta_l**2 / (2.0 * np.pi * length**2) * np.sqrt(EI / MASS)


# ---------------------------------------------------------------- frequencies
def test_simply_supported_frequencies_match_closed_form():
    # Blevins Table 8-1, pinned-pinned: beta_n L = n pi, f_n = n^2 pi/(2 L^2) sqrt(EI/m).
    bridge = paper_bridge(elements=30)
    n = np.arange(1, 4)
    expected = n**2 * np.pi / (2.0 * LENGTH**2) * np.sqrt(EI / MASS)
    # Consistent-mass Hermite elements converge as h^4 (error ~7e-6 for mode 3 at 30 elements),
    # so the 0.1 % asked for is tightened to 1e-5: a lumped mass matrix would fail it.
    np.testing.assert_allclose(bridge.natural_frequencies(3), expected, rtol=1e-5)
    # The paper's bridge frequencies, rounded to 4 digits (docs/bridge.md).
    np.testing.assert_allclose(expected, [4.165, 16.66, 37.48], rtol=5e-4)


def test_modes_are_mass_normalised_and_ascending():
    # Generalised eigenproblem K phi = w^2 M phi: Phi^T M Phi = I, Phi^T K Phi = diag(w^2).
    bridge = paper_bridge(elements=20)
    omega, shapes = bridge.modes()
    assert shapes.shape == (bridge.n_dofs, bridge.n_dofs)
    assert np.all(np.diff(omega) > 0)
    np.testing.assert_allclose(shapes.T @ bridge.mass_matrix @ shapes, np.eye(bridge.n_dofs), atol=1e-10)
    np.testing.assert_allclose(shapes.T @ bridge.stiffness_matrix @ shapes, np.diag(omega**2),
                               rtol=1e-9, atol=1e-9 * omega[-1] ** 2)
    np.testing.assert_allclose(bridge.natural_frequencies(4), omega[:4] / (2 * np.pi), rtol=1e-14)


def test_mode_shape_is_sine_with_positive_sign():
    # Simply supported mode n: phi_n(x) = sqrt(2/(m L)) sin(n pi x / L) (mass-normalised).
    bridge = paper_bridge(elements=40)
    x = np.linspace(0.0, LENGTH, 61)
    for mode in (1, 2, 3):
        exact = np.sqrt(2.0 / (MASS * LENGTH)) * np.sin(mode * np.pi * x / LENGTH)
        np.testing.assert_allclose(bridge.mode_shape(x, mode), exact, atol=1e-5 * exact.max())


def test_two_span_continuous_beam():
    # Two equal spans pinned at 0, L, 2L: mode 1 is antisymmetric (each span a pinned-pinned
    # beam, beta L = pi); mode 2 symmetric (each span clamped-pinned, beta L = 3.926602).
    # Blevins 1979, Table 8-1 and the multi-span discussion (Ch. 8).
    span = LENGTH
    bridge = BridgeModel(length=2 * span, mass_per_length=MASS, flexural_rigidity=EI, elements=60,
                         supports=(Support(0.0), Support(span), Support(2 * span)))
    f = bridge.natural_frequencies(2)
    np.testing.assert_allclose(f[0], beam_frequency(np.pi, span), rtol=1e-5)
    np.testing.assert_allclose(f[1], beam_frequency(3.9266, span), rtol=1e-3)     # brief: 0.1 %
    np.testing.assert_allclose(f[1], beam_frequency(3.92660231, span), rtol=1e-5)  # 8-digit root
    # Mode 1 antisymmetric about the middle support.
    x = np.array([0.3, 0.7]) * span
    left, right = bridge.mode_shape(x, 1), bridge.mode_shape(2 * span - x, 1)
    np.testing.assert_allclose(left, -right, rtol=1e-8)


def test_clamped_pinned_root_value():
    # beta L for clamped-pinned solves tan(bL) = tanh(bL); Blevins lists 3.92660231.
    root = scipy.optimize.brentq(lambda b: np.tan(b) - np.tanh(b), 3.8, 4.0)
    np.testing.assert_allclose(root, 3.9266, rtol=1e-5)


def test_fixed_fixed_first_frequency():
    # Blevins Table 8-1, clamped-clamped: beta_1 L = 4.730041.
    bridge = paper_bridge(supports=(Support(0.0, "fixed"), Support(LENGTH, "fixed")))
    np.testing.assert_allclose(bridge.natural_frequencies(1)[0], beam_frequency(4.730041), rtol=1e-5)
    assert bridge.n_dofs == 2 * 31 - 4


def test_cantilever_first_frequency():
    # Blevins Table 8-1, clamped-free: beta_1 L = 1.875104; one fixed support is enough.
    bridge = paper_bridge(supports=(Support(0.0, "fixed"),))
    np.testing.assert_allclose(bridge.natural_frequencies(1)[0], beam_frequency(1.875104), rtol=1e-5)


def test_very_stiff_springs_approach_pinned():
    # A spring of stiffness k >> bending stiffness acts as a pin; the frequency shift is
    # O(k_beam / k) ~ 1e-8 here, so rtol 1e-5 is safe (independent FE computation: pinned model).
    pinned = paper_bridge()
    springs = paper_bridge(supports=(Support(0.0, "spring", 1e18), Support(LENGTH, "spring", 1e18)))
    np.testing.assert_allclose(springs.natural_frequencies(3), pinned.natural_frequencies(3), rtol=1e-5)
    assert springs.n_dofs == pinned.n_dofs + 2


def test_soft_spring_supports_static_deflection():
    # Beam on two end springs (statically determinate), mid-span load P: rigid settlement
    # P/(2k) plus bending P L^3/(48 EI) (superposition; Roark Table 8.1 case 1e).
    k = 5e7
    load = 1e5
    bridge = paper_bridge(supports=(Support(0.0, "spring", k), Support(LENGTH, "spring", k)))
    u = bridge.static_deflection([LENGTH / 2], [-load])
    expected = -(load / (2 * k) + load * LENGTH**3 / (48 * EI))
    np.testing.assert_allclose(bridge.displacement_at(LENGTH / 2, u), [expected], rtol=1e-9)


def test_midspan_spring_static_deflection():
    # Simply supported beam with a spring k at mid-span, load P there: the beam and the
    # spring act in parallel, delta = P / (48 EI / L^3 + k)  (superposition, Roark 1e).
    k = 2e7
    load = 3e5
    bridge = paper_bridge(supports=(Support(0.0), Support(LENGTH / 2, "spring", k), Support(LENGTH)))
    u = bridge.static_deflection(LENGTH / 2, -load)
    expected = -load / (48 * EI / LENGTH**3 + k)
    np.testing.assert_allclose(bridge.displacement_at(LENGTH / 2, u), [expected], rtol=1e-9)


# ---------------------------------------------------------------- statics
def test_static_midspan_deflection():
    # Roark Table 8.1 case 1e: simply supported, central load P: delta = P L^3 / (48 EI).
    # Hermite elements are nodally exact, so rtol 1e-6 is generous.
    load = 2e5
    bridge = paper_bridge(elements=30)
    u = bridge.static_deflection([LENGTH / 2], [-load])
    midspan = bridge.displacement_at(LENGTH / 2, u)[0]
    np.testing.assert_allclose(midspan, -load * LENGTH**3 / (48 * EI), rtol=1e-6)


def test_static_deflection_load_between_nodes_is_nodally_exact():
    # Roark Table 8.1 case 1e, load P at a (b = L - a): for x <= a,
    # w = -P b x (L^2 - b^2 - x^2) / (6 L EI); by symmetry for x >= a with a <-> b.
    # With consistent loads, Hermite elements reproduce nodal values exactly (Tong 1969).
    load, a = 1e5, 0.37 * LENGTH
    b = LENGTH - a
    bridge = paper_bridge(elements=17)
    u = bridge.static_deflection(a, -load)
    x = bridge.node_positions
    left = -load * b * x * (LENGTH**2 - b**2 - x**2) / (6 * LENGTH * EI)
    xr = LENGTH - x
    right = -load * a * xr * (LENGTH**2 - a**2 - xr**2) / (6 * LENGTH * EI)
    expected = np.where(x <= a, left, right)
    np.testing.assert_allclose(bridge.displacement_at(x, u), expected, rtol=1e-9, atol=1e-15)


def test_loads_off_the_bridge_do_nothing():
    # A force outside [0, L] is not on the beam: zero load vector and deflection.
    bridge = paper_bridge()
    np.testing.assert_array_equal(bridge.static_deflection([-1.0, LENGTH + 0.5], [1e5, 1e5]),
                                  np.zeros(bridge.n_dofs))


# ---------------------------------------------------------------- shape functions
def cubic(x, coefficients):
    a, b, c, d = coefficients
    return (a + b * x + c * x**2 + d * x**3, b + 2 * c * x + 3 * d * x**2, 2 * c + 6 * d * x)


def nodal_vector(bridge, coefficients):
    """Full nodal vector [w0, th0, ...] of a cubic, restricted to the free dofs."""
    w, slope, _ = cubic(bridge.node_positions, coefficients)
    full = np.column_stack([w, slope]).ravel()
    return full[bridge.free_dofs], full


@pytest.mark.parametrize("supports", ["springs", "simply_supported"])
def test_shape_functions_reproduce_cubic(supports):
    # Hermite cubics interpolate any cubic exactly (Przemieniecki 1968, Sec. 5.6).
    rng = np.random.default_rng(20240601)
    if supports == "springs":
        # All dofs free: a general cubic.
        bridge = paper_bridge(elements=7, supports=(Support(0.0, "spring", 1e6),
                                                    Support(LENGTH, "spring", 1e6)))
        coefficients = rng.normal(size=4) * np.array([1.0, 1 / LENGTH, 1 / LENGTH**2, 1 / LENGTH**3])
        assert bridge.n_dofs == 2 * 8
    else:
        # w = x (L - x)(x + 1) / L^3 vanishes at both pins (constrained dofs removed).
        bridge = paper_bridge(elements=7)
        # x (L - x)(x + 1) = L x + (L - 1) x^2 - x^3
        coefficients = np.array([0.0, LENGTH, LENGTH - 1.0, -1.0]) / LENGTH**3
    u, full = nodal_vector(bridge, coefficients)
    if supports == "simply_supported":
        np.testing.assert_allclose(full[[0, -2]], 0.0, atol=1e-15)
    x = np.concatenate([rng.uniform(0.0, LENGTH, 200), bridge.node_positions])
    exact = cubic(x, coefficients)
    for derivative in range(3):
        computed = bridge.displacement_at(x, u, derivative=derivative)
        scale = np.abs(exact[derivative]).max()
        np.testing.assert_allclose(computed, exact[derivative], rtol=0, atol=1e-10 * scale)


def test_shape_functions_zero_off_bridge_and_sparse_matches_dense():
    bridge = paper_bridge(elements=10, supports=(Support(0.0, "fixed"), Support(12.0, "spring", 1e8),
                                                Support(LENGTH)))
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-5.0, LENGTH + 5.0, 100), [0.0, LENGTH, -1e-12, LENGTH + 1e-12],
                        bridge.node_positions])
    dofs, *values = bridge.shape_function_rows(x)
    assert dofs.shape == (x.size, 4) and dofs.dtype.kind == "i"
    off = (x < 0) | (x > LENGTH)
    assert np.all(dofs[off] == -1)
    for derivative in range(3):
        dense = bridge.shape_functions(x, derivative)
        assert dense.shape == (x.size, bridge.n_dofs)
        np.testing.assert_array_equal(dense[off], 0.0)
        np.testing.assert_array_equal(values[derivative][dofs < 0], 0.0)
        # Rebuild the dense form from the sparse one independently (loop, test only).
        rebuilt = np.zeros_like(dense)
        for i in range(x.size):
            for k in range(4):
                if dofs[i, k] >= 0:
                    rebuilt[i, dofs[i, k]] += values[derivative][i, k]
        np.testing.assert_allclose(rebuilt, dense, rtol=0, atol=0)
    # The fixed end constrains w and theta at x = 0: every shape function vanishes there.
    np.testing.assert_array_equal(bridge.shape_functions([0.0], 0), 0.0)


def test_shape_function_derivatives_match_finite_differences():
    # Central differences, O(step^2) error ~ 1e-10 relative for the cubics with step 1e-4 m;
    # points kept 1e-3 m from nodes so the stencil stays inside one element.
    bridge = paper_bridge(elements=10)
    rng = np.random.default_rng(3)
    h = bridge.element_length
    x = rng.integers(0, 10, 50) * h + rng.uniform(1e-3, h - 1e-3, 50)
    step = 1e-4
    for derivative in (1, 2):
        plus = bridge.shape_functions(x + step, derivative - 1)
        minus = bridge.shape_functions(x - step, derivative - 1)
        finite = (plus - minus) / (2 * step)
        exact = bridge.shape_functions(x, derivative)
        np.testing.assert_allclose(finite, exact, rtol=0, atol=1e-6 * np.abs(exact).max())


def test_node_and_end_element_choice():
    # At an interior node x_k the element to the right is used (xi = 0); at x = L the last
    # element (xi = 1).  w and w' are continuous, so both choices agree for them.
    bridge = paper_bridge(elements=5)
    dofs, N, dN, _ = bridge.shape_function_rows([bridge.node_positions[2], LENGTH])
    # Node 2: w-dof of node 2 is free index 2*2 - 1 = 3 (w0 removed); N = [1, 0, 0, 0].
    assert dofs[0, 0] == bridge.free_dofs.tolist().index(4)
    np.testing.assert_allclose(N[0], [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    # x = L: right end of the last element; w_L constrained (-1), theta_L free.
    assert dofs[1, 2] == -1 and dofs[1, 3] == bridge.n_dofs - 1
    np.testing.assert_allclose(dN[1], [0.0, 0.0, 0.0, 1.0], atol=1e-15)


def test_scalar_and_vector_x_agree():
    bridge = paper_bridge()
    np.testing.assert_array_equal(bridge.shape_functions(7.3), bridge.shape_functions([7.3]))


# ---------------------------------------------------------------- damping
def modal_damping_ratios(bridge):
    # For mass-normalised shapes, zeta_n = phi_n^T C phi_n / (2 omega_n)  (Clough & Penzien 12-5).
    omega, shapes = bridge.modes()
    return np.einsum("in,ij,jn->n", shapes, bridge.damping_matrix, shapes) / (2 * omega), omega, shapes


def test_rayleigh_damping_holds_on_fit_modes():
    bridge = paper_bridge(damping_ratio=0.02, damping_modes=(1, 3))
    zeta, omega, shapes = modal_damping_ratios(bridge)
    np.testing.assert_allclose(zeta[[0, 2]], 0.02, rtol=1e-10)
    # zeta(omega) = alpha/(2 omega) + beta omega/2 is convex with equal values at the fit
    # modes, so it is smaller in between and larger outside (Clough & Penzien Fig. 12-3).
    assert zeta[1] < 0.02
    assert zeta[3] > 0.02
    # Independent: closed-form coefficients from the two frequencies.
    w1, w3 = omega[0], omega[2]
    alpha, beta = bridge.rayleigh_coefficients
    np.testing.assert_allclose([alpha, beta], [0.04 * w1 * w3 / (w1 + w3), 0.04 / (w1 + w3)], rtol=1e-12)
    # Rayleigh damping is classical: Phi^T C Phi is diagonal.
    modal = shapes.T @ bridge.damping_matrix @ shapes
    off_diagonal = modal - np.diag(np.diag(modal))
    assert np.abs(off_diagonal).max() < 1e-9 * np.abs(np.diag(modal)).max()


def test_default_damping_modes_are_first_two():
    bridge = paper_bridge()
    zeta, _, _ = modal_damping_ratios(bridge)
    np.testing.assert_allclose(zeta[:2], 0.02, rtol=1e-10)


def test_zero_damping_gives_zero_matrix():
    bridge = paper_bridge(damping_ratio=0.0)
    assert bridge.rayleigh_coefficients == (0.0, 0.0)
    np.testing.assert_array_equal(bridge.damping_matrix, 0.0)


# ---------------------------------------------------------------- structure
def test_matrix_shapes_symmetry_and_read_only():
    bridge = paper_bridge(elements=12)
    assert bridge.node_positions.shape == (13,)
    assert bridge.n_dofs == 2 * 13 - 2
    np.testing.assert_array_equal(bridge.free_dofs, np.delete(np.arange(26), [0, 24]))
    for matrix in (bridge.mass_matrix, bridge.stiffness_matrix, bridge.damping_matrix):
        assert matrix.shape == (bridge.n_dofs, bridge.n_dofs)
        np.testing.assert_array_equal(matrix, matrix.T)
        with pytest.raises(ValueError):
            matrix[0, 0] = 1.0
    # Total mass: a rigid unit translation of a free-free beam carries m L (consistent mass).
    free = paper_bridge(elements=12, supports=(Support(0.0, "spring", 1.0), Support(LENGTH, "spring", 1.0)))
    translation = np.tile([1.0, 0.0], 13)
    np.testing.assert_allclose(translation @ free.mass_matrix @ translation, MASS * LENGTH, rtol=1e-13)


def test_replace_length_keeps_default_supports():
    bridge = dataclasses.replace(paper_bridge(), length=40.0)
    assert bridge.supports is None
    assert bridge.effective_supports[1].position == 40.0


def test_large_mesh_builds_quickly():
    # 200 elements (400 dofs): vectorised assembly and eigh stay well under a second.
    bridge = paper_bridge(elements=200)
    np.testing.assert_allclose(bridge.natural_frequencies(1), beam_frequency(np.pi), rtol=1e-6)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("field, value, unit", [
    ("length", 0.0, "m"), ("length", -3.0, "m"), ("length", float("nan"), "m"),
    ("mass_per_length", -1.0, "kg/m"), ("flexural_rigidity", 0.0, "N m^2"),
    ("damping_ratio", 1.0, "dimensionless"), ("damping_ratio", -0.1, "dimensionless"),
])
def test_bad_scalar_fields(field, value, unit):
    arguments = dict(length=LENGTH, mass_per_length=MASS, flexural_rigidity=EI)
    arguments[field] = value
    with pytest.raises(ValueError, match=field) as info:
        BridgeModel(**arguments)
    assert repr(value) in str(info.value) and unit in str(info.value)


@pytest.mark.parametrize("value", [0, -2, 2.5, True, "30"])
def test_bad_elements(value):
    with pytest.raises(ValueError, match="elements"):
        paper_bridge(elements=value)


@pytest.mark.parametrize("value", [(1, 1), (0, 2), (1,), (1, 2, 3), (1.0, 2), (1, 61)])
def test_bad_damping_modes(value):
    with pytest.raises(ValueError, match="damping_modes"):
        paper_bridge(damping_modes=value)


def test_bad_supports():
    with pytest.raises(ValueError, match=r"supports\[1\]\.position.*m"):
        paper_bridge(supports=(Support(0.0), Support(10.5)))          # not at a node (h = 1 m)
    with pytest.raises(ValueError, match=r"supports\[1\]\.position"):
        paper_bridge(supports=(Support(0.0), Support(31.0)))          # beyond the end
    with pytest.raises(ValueError, match="duplicates"):
        paper_bridge(supports=(Support(0.0), Support(0.0, "spring", 1e6), Support(LENGTH)))
    with pytest.raises(ValueError, match="rigid-body"):
        paper_bridge(supports=(Support(15.0),))                       # a single pin
    with pytest.raises(ValueError, match="rigid-body"):
        paper_bridge(supports=())
    with pytest.raises(ValueError, match=r"supports\[0\] must be a Support"):
        paper_bridge(supports=(0.0, 30.0))
    # A position within 1e-9 L of a node is accepted.
    assert paper_bridge(supports=(Support(1e-11), Support(LENGTH - 1e-11))).n_dofs == 60


def test_too_coarse_mesh_rejected():
    # One fixed-fixed element has no free dof at all.
    with pytest.raises(ValueError, match="elements=1"):
        paper_bridge(elements=1, supports=(Support(0.0, "fixed"), Support(LENGTH, "fixed")))


def test_bad_support_fields():
    with pytest.raises(ValueError, match=r"position.*-1\.0 m"):
        Support(-1.0)
    with pytest.raises(ValueError, match="kind"):
        Support(0.0, "roller")
    with pytest.raises(ValueError, match=r"stiffness.*N/m"):
        Support(0.0, "spring", 0.0)
    with pytest.raises(ValueError, match=r"stiffness.*N/m"):
        Support(0.0, "pinned", 1e6)


def test_bad_method_arguments():
    bridge = paper_bridge()
    with pytest.raises(ValueError, match="derivative"):
        bridge.shape_functions([1.0], 3)
    with pytest.raises(ValueError, match="x must be finite"):
        bridge.shape_function_rows([np.nan])
    with pytest.raises(ValueError, match="count"):
        bridge.modes(0)
    with pytest.raises(ValueError, match="count"):
        bridge.modes(bridge.n_dofs + 1)
    with pytest.raises(ValueError, match="forces"):
        bridge.static_deflection([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="displacement"):
        bridge.displacement_at(1.0, np.zeros(3))
    with pytest.raises(ValueError, match="mode"):
        bridge.mode_shape(1.0, 0)
    # natural_frequencies caps count at n_dofs (coarse meshes keep the default working).
    coarse = paper_bridge(elements=1)
    assert coarse.natural_frequencies().shape == (2,)


def test_fine_mesh_modes_reproduce_the_static_deflection():
    # Modal expansion of the static solution, u = sum phi phi^T f / omega^2, equals K^-1 f
    # exactly when all modes are kept (mass-normalised modes: Phi Phi^T = K^-1 ... via
    # Phi Lambda^-1 Phi^T = K^-1). The stiff 200-element problem (omega_max^2/omega_1^2 ~ 1e10)
    # is where eigh(K, M) loses ~5e-8; the flexibility form keeps it to round-off.
    bridge = BridgeModel(length=30.0, mass_per_length=36000.0, flexural_rigidity=205e9, elements=200)
    omega, shapes = bridge.modes()
    load = bridge.load_vector([15.0], [-1e5])
    modal = shapes @ ((shapes.T @ load) / omega**2)
    static = bridge.static_deflection([15.0], [-1e5])
    np.testing.assert_allclose(modal, static, rtol=0, atol=1e-10 * np.max(np.abs(static)))
