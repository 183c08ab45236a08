"""Contact-point accelerations of a three-axle truck, and which sensors it needs.

The paper's bridge and road (paper-two-axle scenario) with the three-axle
preset (representative parameters, see docs/vehicles.md) instead of the
two-axle truck. With accelerometers alone the augmented system is not
observable (a static offset of the middle wheel gives no steady
acceleration), so no estimator is run for that set; adding the three
suspension elongations makes it observable, and the AKF then recovers every
wheel's contact-point acceleration.
"""

from vbitools.modelling.contact_point import contact_point_model, discretize, observability
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import run_estimation

ACCELERATIONS = ["body", "pitch", "axle0", "axle1", "axle2"]
ELONGATIONS = ["suspension0", "suspension1", "suspension2"]


def main() -> None:
    base = ["vehicle.model=three-axle", f"sensors.accelerations={ACCELERATIONS}"]
    vehicle = load_scenario("paper-two-axle", base).vehicle_model()
    for label, elongations in (("accelerations only", []), ("accelerations + elongations", ELONGATIONS)):
        model = contact_point_model(vehicle, accelerations=ACCELERATIONS, elongations=elongations)
        report = observability(discretize(model.continuous, 1e-3))
        print(f"{label:<28} rank {report.rank}/{report.n_states}  "
              f"{'observable' if report.observable else 'NOT observable'}")
    scenario = load_scenario("paper-two-axle", base + [f"sensors.elongations={ELONGATIONS}"])
    metrics = run_estimation(scenario).metrics
    for wheel, error, corr in zip(metrics["wheels"], metrics["relative_rms_error"], metrics["correlation"]):
        print(f"{wheel:<22} relative RMS error {100 * error:.2f} %, correlation {corr:.5f}")
    residual = metrics["residual"]
    print(f"residual (axle 1 minus axle 0, < 45 Hz): correlation {residual['correlation']:.4f}")


if __name__ == "__main__":
    main()
