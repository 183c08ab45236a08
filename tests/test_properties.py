"""Property-based tests (hypothesis, derandomised in conftest.py) of the vehicle and contact-point models
and of the augmented Kalman filter's covariance recursion.

* Random valid vehicles (the preset families with random masses, springs, dampers and
  geometry) give symmetric mass, stiffness and damping matrices, M positive definite
  and K, C positive semi-definite;
* their contact-point models are stable (every pole in the closed left half-plane; only
  the 2 (p - m0) zero poles of the contact motion that is not a rigid motion sit on the
  axis) and their transfer function does not change with the contact mass -- neither
  between 1e-9 and 1e6 kg nor against the paper's own modal formulas (Eqs. 23-27 of "A
  generalized contact point response estimation via on-board sensing");
* the AKF covariance recursion (Eqs. 34-35, Joseph form) keeps P symmetric positive
  definite for noise covariances spanning 1e-15 to 1e12 and over 10^6 steps.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from vbitools.physics import vehicles
from vbitools.estimation import augmented_model, predict, update
from vbitools.modelling.contact_point import contact_point_model, discretize

FREQUENCIES = 2 * np.pi * np.logspace(-1, 2.5, 25)      # 0.1 - 316 Hz, rad/s


def _log_uniform(low, high):
    return st.floats(np.log10(low), np.log10(high)).map(lambda exponent: float(10.0 ** exponent))


def _pair(strategy, count):
    return st.tuples(*([strategy] * count))


MASS = _log_uniform(20.0, 3e4)               # kg
STIFFNESS = _log_uniform(1e4, 1e7)           # N/m
DAMPING = _log_uniform(50.0, 1e5)            # N s/m
DISTANCE = st.floats(0.3, 6.0)               # m


@st.composite
def random_vehicles(draw):
    family = draw(st.sampled_from(["sprung-mass", "quarter-car", "two-axle", "three-axle"]))
    if family == "sprung-mass":
        return vehicles.sprung_mass(body_mass=draw(MASS), suspension_stiffness=draw(STIFFNESS),
                                    suspension_damping=draw(DAMPING))
    if family == "quarter-car":
        return vehicles.quarter_car(body_mass=draw(MASS), axle_masses=draw(_pair(MASS, 1)),
                                    suspension_stiffness=draw(_pair(STIFFNESS, 1)),
                                    suspension_damping=draw(_pair(DAMPING, 1)),
                                    tyre_stiffness=draw(_pair(STIFFNESS, 1)), tyre_damping=draw(_pair(DAMPING, 1)))
    count = 2 if family == "two-axle" else 3
    builder = vehicles.two_axle if count == 2 else vehicles.three_axle
    distances = list(draw(_pair(DISTANCE, count)))
    if count == 3:
        distances[2] = distances[1] + distances[2]            # rear axles behind one another
    return builder(body_mass=draw(MASS), pitch_inertia=draw(_log_uniform(50.0, 2e5)),
                   axle_masses=draw(_pair(MASS, count)), suspension_stiffness=draw(_pair(STIFFNESS, count)),
                   suspension_damping=draw(_pair(DAMPING, count)), tyre_stiffness=draw(_pair(STIFFNESS, count)),
                   tyre_damping=draw(_pair(DAMPING, count)), axle_distances=tuple(distances))


def _full_model(vehicle, contact_mass):
    return contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                               contact_mass=contact_mass)


def _response(A, B, C, D, omega=FREQUENCIES):
    n = A.shape[0]
    return np.stack([C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D for w in omega])


@settings(max_examples=40)
@given(random_vehicles())
def test_random_vehicles_have_symmetric_semidefinite_matrices(vehicle):
    M, K, C = (np.asarray(m, dtype=float) for m in (vehicle.mass_matrix, vehicle.stiffness_matrix,
                                                    vehicle.damping_matrix))
    for matrix in (M, K, C):
        np.testing.assert_array_equal(matrix, matrix.T)
    assert np.linalg.eigvalsh(M)[0] > 0.0
    for matrix in (K, C):
        assert np.linalg.eigvalsh(matrix)[0] >= -1e-12 * max(np.abs(matrix).max(), 1.0)
    # The coupled (tyres on a fixed road) stiffness is positive definite: the vehicle stands on its tyres.
    assert np.linalg.eigvalsh(np.asarray(vehicle.coupled_stiffness, dtype=float))[0] > 0.0


@settings(max_examples=40)
@given(random_vehicles())
def test_random_contact_point_models_are_stable(vehicle):
    model = _full_model(vehicle, 1e-3)
    eigenvalues = np.linalg.eigvals(model.A_c)
    scale = np.abs(eigenvalues).max()
    assert np.all(eigenvalues.real <= 1e-9 * scale)
    # Exactly 2 (p - m0) poles at zero: the contact displacement patterns that are not rigid motions.
    expected_zero = 2 * (vehicle.n_axles - model.rigid_mode_count)
    zero = np.abs(eigenvalues) <= 1e-7 * scale
    assert int(np.sum(zero)) == expected_zero
    assert np.all(eigenvalues[~zero].real < 0.0)


@settings(max_examples=30)
@given(random_vehicles())
def test_random_transfer_functions_do_not_change_with_the_contact_mass(vehicle):
    reference = _full_model(vehicle, 1e-3)
    response = _response(reference.A_c, reference.B_c, reference.G, reference.J)
    scale = np.abs(response).max(axis=(0, 2), keepdims=True)
    for contact_mass in (1e-9, 1e6):
        model = _full_model(vehicle, contact_mass)
        other = _response(model.A_c, model.B_c, model.G, model.J)
        assert np.max(np.abs(other - response) / scale) < 1e-9
    # Independent realisation: the paper's modal matrices (Eqs. 23, 26) from I_flex, Lambda_flex, Z_flex,
    # I_mod at a moderate contact mass, where the literal products keep their digits.
    modal = _full_model(vehicle, 1.0)
    m_f = modal.flexible_mode_count
    n_acc = len(modal.accelerations)
    A = np.block([[np.zeros((m_f, m_f)), np.eye(m_f)],
                  [modal.I_flex @ modal.Lambda_flex, modal.I_flex @ modal.Z_flex]])
    B = np.vstack([np.zeros((m_f, vehicle.n_axles)),
                   modal.Phi_flex.T @ modal.W @ np.linalg.inv(modal.W_Phi_Phi_W)])
    G = np.vstack([np.hstack([modal.H @ modal.I_mod @ modal.Lambda_flex, modal.H @ modal.I_mod @ modal.Z_flex]),
                   np.hstack([modal.S @ modal.Psi @ modal.Phi_flex, np.zeros((len(modal.elongations), m_f))])])
    assert G.shape[0] == n_acc + len(modal.elongations)
    paper = _response(A, B, G, modal.J)
    assert np.max(np.abs(paper - response) / scale) < 1e-5


# --- the covariance recursion of the AKF ------------------------------------------------------------


def _two_axle_discrete():
    vehicle = vehicles.two_axle()
    return discretize(_full_model(vehicle, 1e-3), 1e-3)


SYSTEM = _two_axle_discrete()


def _assert_spd(P, label):
    """Symmetric, and positive definite to working precision.

    A covariance whose condition number exceeds 1/eps (a direction measured far better than
    another is uncertain, e.g. Q_x = Q_u = 1 with R = 1e-6) cannot have all its eigenvalues
    resolved; its smallest computed eigenvalue is then +-eps ||P||. The test accepts down to
    -n eps lambda_max (n = 12 states) and requires a positive diagonal.
    """
    np.testing.assert_array_equal(P, P.T, err_msg=label)
    eigenvalues = np.linalg.eigvalsh(P)
    floor = P.shape[0] * np.finfo(float).eps * eigenvalues[-1]
    assert eigenvalues[-1] > 0.0 and eigenvalues[0] >= -floor, (label, eigenvalues[0], eigenvalues[-1])
    assert np.all(np.diagonal(P) > 0.0), label


def _recursion(model, P, steps, check_every):
    """The covariance recursion of Eqs. 34-35 alone (the mean does not change P).

    ``_covariance_step`` is the step the filter itself runs (Joseph-form update, then the
    prediction); the public ``update``/``predict`` pair is checked against it once.
    """
    from vbitools.estimation.covariances import _covariance_step

    x = np.zeros(model.n_augmented)
    _, P_filt_public, _, _ = update(x, P, np.zeros(model.C.shape[0]), model.C, model.R)
    _, P_next_public = predict(x, P_filt_public, model.A, model.Q)
    for step in range(steps):
        _, P_filt, P_next, _, _, _ = _covariance_step(P, model.A, model.C, model.R, model.Q)
        if step == 0:
            np.testing.assert_allclose(P_next, P_next_public, rtol=1e-12, atol=1e-14 * np.abs(P_next).max())
        if step % check_every == 0:
            _assert_spd(P_filt, f"posterior at step {step}")
            _assert_spd(P_next, f"prior at step {step + 1}")
        P = P_next
    return P


@settings(max_examples=30)
@given(scale_exponent=st.integers(-15, 12), state_ratio=st.integers(-8, 0), measurement_ratio=st.integers(-6, 6),
       prior_ratio=st.integers(-3, 3))
def test_covariances_stay_symmetric_positive_definite_from_1e_minus_15_to_1e12(
        scale_exponent, state_ratio, measurement_ratio, prior_ratio):
    # Q_u = 10^s anywhere in 1e-15 ... 1e12, with Q_x, R and P0 within 8, 6 and 3 decades of it:
    # 150 steps of the Joseph-form recursion stay symmetric positive definite, and the covariance
    # scales exactly with 10^s (Eqs. 34-35 are homogeneous of degree one in (P, Q, R); the gain is not
    # changed), to 1e-9 relative.
    # (Independent extremes, e.g. P0 = 1e12 with R = 1, lose PD in double precision: 1e12/1 exceeds
    # what the covariance form of the update resolves; a square-root filter would be needed.)
    def run(scale):
        model = augmented_model(SYSTEM, input_variance=scale, state_variance=scale * 10.0 ** state_ratio,
                                measurement_variance=scale * 10.0 ** measurement_ratio, check=False)
        P0 = scale * 10.0 ** prior_ratio * np.eye(model.n_augmented)
        return _recursion(model, P0, 150, 1)

    scale = 10.0 ** scale_exponent
    P = run(scale)
    _assert_spd(P, "final prior")
    reference = run(1.0)
    np.testing.assert_allclose(P / scale, reference, rtol=1e-9, atol=1e-9 * np.abs(reference).max())


def _long_run(steps):
    model = augmented_model(SYSTEM, input_variance=1.0, state_variance=1e-12, measurement_variance=1e-6)
    P = _recursion(model, np.eye(model.n_augmented), steps, max(steps // 200, 1))
    _assert_spd(P, "final prior")
    return model, P


def test_covariance_recursion_stays_positive_definite_over_20000_steps():
    model, P = _long_run(20_000)
    # It has reached the steady state (the discrete Riccati equation) and stays there.
    from vbitools.estimation.covariances import _covariance_step

    P_next = _covariance_step(P, model.A, model.C, model.R, model.Q)[2]
    np.testing.assert_allclose(P_next, P, atol=1e-9 * np.abs(P).max())


@pytest.mark.slow
def test_covariance_recursion_stays_positive_definite_over_a_million_steps():
    _long_run(1_000_000)
