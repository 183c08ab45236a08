"""The one estimation problem type, its vocabulary and the helpers the estimators share."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from vbitools.modelling import contact_point as contact_model
from vbitools.physics import vehicles
from vbitools._validation import read_only
from vbitools.errors import ParameterError
from vbitools.estimation import AugmentedModel, augmented_model, update
from vbitools.estimation._family import FamilyProblem, family_problem
from vbitools.estimation.akf import KalmanSetup, kalman_setup
from vbitools.estimation.covariances import measurement_noise_covariance
from vbitools.estimation.problem import StateSpaceProblem, state_space_problem

DT = 1e-3  # s


@pytest.fixture(scope="module")
def system():
    """Paper two-axle truck, body accelerations and both elongations, Tustin at 1 kHz."""
    vehicle = vehicles.two_axle()
    return contact_model.discrete_model(vehicle, DT, accelerations=vehicle.dof_names,
                                        elongations=vehicle.suspension_names)[1]


def test_the_old_names_are_the_problem_type():
    assert KalmanSetup is StateSpaceProblem and FamilyProblem is StateSpaceProblem
    assert family_problem is state_space_problem


def test_the_kalman_setup_and_the_family_problem_hold_the_same_matrices(system):
    rng = np.random.default_rng(3)
    y = rng.normal(scale=1e-3, size=(50, system.noutputs))
    family = state_space_problem(system, y, state_variance=1e-10, measurement_std=1e-3, method="jis")
    setup = kalman_setup(system, y, input_variance=2.0, state_variance=1e-10, measurement_std=1e-3)
    for name in ("A", "B", "C", "D", "R", "Q_x", "y"):
        np.testing.assert_array_equal(getattr(family, name), getattr(setup, name), err_msg=name)
    # the discrete system's own matrices, and R = diag(std^2) as measurement_std says
    np.testing.assert_array_equal(setup.C, system.C)
    np.testing.assert_array_equal(setup.R, 1e-6 * np.eye(system.noutputs))
    np.testing.assert_array_equal(setup.Q_u, 2.0 * np.eye(system.ninputs))
    assert setup.measurements is setup.y and family.model is None and family.Q_u is None
    # the augmented model is [A B; 0 I], [C D], blockdiag(Q_x, Q_u) of the same matrices
    n = setup.n_states
    np.testing.assert_array_equal(setup.model.C, np.hstack([setup.C, setup.D]))
    np.testing.assert_array_equal(setup.model.A[:n, n:], setup.B)
    np.testing.assert_array_equal(setup.model.input_variance, setup.Q_u)


@pytest.mark.parametrize("given, fragment", [
    ({}, "give exactly one of measurement_variance"),
    ({"measurement_variance": 1.0, "measurement_std": 1.0}, "give exactly one of measurement_variance"),
    ({"measurement_variance": -1.0}, "measurement_variance must be positive definite"),
    ({"measurement_std": 0.0}, "std must be finite and positive"),
])
def test_one_check_of_the_measurement_noise(given, fragment):
    with pytest.raises(ParameterError, match=fragment):
        measurement_noise_covariance(2, **given)
    with pytest.raises(ParameterError, match=f"dkf: {fragment}" if "exactly" in fragment else fragment):
        measurement_noise_covariance(2, method="dkf", **given)


def test_the_two_measurement_settings_give_the_same_R():
    np.testing.assert_array_equal(measurement_noise_covariance(2, measurement_std=[0.1, 0.2]),
                                  measurement_noise_covariance(2, measurement_variance=[0.1**2, 0.2**2]))


def test_update_accepts_the_old_name_of_C_with_a_warning(system):
    model = augmented_model(system, input_variance=1.0, measurement_variance=1e-6, check=False)
    x, P = np.zeros(model.n_augmented), np.eye(model.n_augmented)
    y = np.linspace(-1.0, 1.0, model.n_outputs)
    new = update(x, P, y, model.C, model.R)
    with pytest.warns(DeprecationWarning, match="G is now called C"):
        old = update(x, P, y, G=model.C, R=model.R)
    for a, b in zip(new, old):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ParameterError, match="give C only"):
        update(x, P, y, model.C, model.R, G=model.C)


def test_the_augmented_model_accepts_the_old_name_of_C(system):
    model = augmented_model(system, input_variance=1.0, measurement_variance=1e-6, check=False)
    fields = {"A": model.A, "Q": model.Q, "R": model.R, "n_states": model.n_states,
              "state_names": model.state_names, "input_names": model.input_names,
              "output_names": model.output_names, "dt": model.dt}
    with pytest.warns(DeprecationWarning, match="G is now called C"):
        old = AugmentedModel(G=model.C, **fields)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = AugmentedModel(C=model.C, **fields)
        assert new.G is new.C
    np.testing.assert_array_equal(old.C, new.C)
    with pytest.raises(ParameterError, match="Q is required"):
        AugmentedModel(A=model.A, C=model.C, R=model.R, n_states=model.n_states)


def test_read_only_copies_unless_told_and_keeps_a_given_type():
    source = np.arange(3)
    copied = read_only(source)
    assert copied.dtype == float and not copied.flags.writeable and source.flags.writeable
    marked = read_only(source, dtype=None, copy=False)
    assert marked is source and marked.dtype == source.dtype and not source.flags.writeable


def test_the_discrete_model_is_the_discretised_contact_point_model():
    vehicle = vehicles.two_axle()
    built, system = contact_model.discrete_model(vehicle, DT, accelerations=("body",), discretization="zoh")
    reference = contact_model.contact_point_model(vehicle, accelerations=("body",))
    np.testing.assert_array_equal(built.continuous.A, reference.continuous.A)
    again = contact_model.discretize(reference, DT, method="zoh")
    np.testing.assert_array_equal(system.A, again.A)
    np.testing.assert_array_equal(system.D, again.D)
    # a built model is only discretised
    same, tustin = contact_model.discrete_model(None, DT, model=built)
    assert same is built and tustin.dt == DT
