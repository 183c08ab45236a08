"""Can the five contact-point accelerations of a tractor-semitrailer be estimated, and from which sensors?

The vehicle is described component by component in ``articulated_truck.toml``
(two bodies joined by a pin at the fifth wheel, five axles) and crosses the
paper's 30 m bridge. The script

1. derives its contact-point model symbolically (one symbol per component,
   basis route: 10 flexible modes have no closed-form eigenvectors) and
   checks the derived model, with the numbers substituted, against the
   numeric route (transfer functions, 0.1-100 Hz);
2. surveys the observability of the augmented system for sensor sets;
3. estimates the five contact-point accelerations with the augmented Kalman
   filter from every DOF accelerometer and every suspension elongation.

To stay fast in the test suite the run is shortened (``--set run.entry_time=1``
instead of 5 s of approach; the default ``main(entry_time=5.0)`` is the
scenario's own setting).
"""

from pathlib import Path

import numpy as np

from vbitools.modelling.contact_point import contact_point_model, observability_survey
from vbitools.pipeline.scenario import load_scenario
from vbitools.modelling.symbolic import derive_contact_point_model
from vbitools.pipeline.estimate import run_estimation

SCENARIO = Path(__file__).with_name("articulated_truck.toml")


def main(entry_time: float = 1.0) -> None:
    scenario = load_scenario(SCENARIO, [f"run.entry_time={entry_time}"])
    description = scenario.vehicle_description()
    vehicle = description.assemble()

    # 1. Symbolic model, substituted, against the numeric route.
    derived = derive_contact_point_model(description)
    print(f"symbolic model: {len(derived.symbols)} symbols, {len(derived.state_names)} states; {derived.route_note}")
    symbolic = derived.numeric_state_space(None, contact_mass=scenario["model"]["contact_mass"])
    numeric = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                                  contact_mass=scenario["model"]["contact_mass"]).continuous
    frequencies = 2j * np.pi * np.logspace(-1, 2, 30)
    a, b = np.asarray(symbolic(frequencies, squeeze=False)), np.asarray(numeric(frequencies, squeeze=False))
    difference = np.max(np.abs(a - b) / np.abs(b).max(axis=(1, 2), keepdims=True))
    print(f"symbolic vs numeric transfer functions: max relative difference {difference:.1e}")

    # 2. Observability of sensor sets (Tustin, the scenario's time step).
    tractor_only = (["tractor", "tractor_pitch"], [])
    sets = {"tractor heave + pitch": tractor_only,
            "all accelerations": (list(vehicle.dof_names), []),
            "all elongations": ([], list(vehicle.suspension_names)),
            "accelerations + elongations": (list(vehicle.dof_names), list(vehicle.suspension_names))}
    for label, report in observability_survey(vehicle, scenario["run"]["time_step"], sensor_sets=sets).items():
        print(f"{label:<28} rank {report.rank}/{report.n_states}  "
              f"{'observable' if report.observable else 'NOT observable'}")

    # 3. Estimation from every accelerometer and elongation (noise-free, the scenario's sensors).
    metrics = run_estimation(scenario).metrics
    for wheel, error, corr in zip(metrics["wheels"], metrics["relative_rms_error"], metrics["correlation"]):
        print(f"{wheel:<22} relative RMS error {100 * error:.2f} %, correlation {corr:.5f}")


if __name__ == "__main__":
    main(entry_time=5.0)
