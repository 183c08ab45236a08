"""Does the residual of the *estimated* contact-point accelerations show the bridge frequencies?

The paper's §4.2 case (two-axle truck, class A road, 72 km/h): estimate
both wheels' contact-point acceleration from on-board sensors, form the
residual (rear minus front wheel at the same position), and pick the
spectral peaks while the vehicle is on the bridge. Compare with the bridge's
FE frequencies.
"""

import numpy as np

from vbitools.signals.analysis import identify_frequencies, lowpass, residual_response
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import run_estimation


def main() -> None:
    # The smoother with the paper's fixed variances (aks would otherwise start from its own defaults).
    scenario = load_scenario("paper-two-axle", ["estimator.input_variance=1e6", "estimator.state_variance=4e-11"],
                             estimator="aks")
    outcome = run_estimation(scenario)
    simulation = outcome.simulation
    spacing = float(simulation.axle_offsets[1] - simulation.axle_offsets[0])
    time, residual = residual_response(simulation.time, outcome.result.input_estimate,
                                       speed=simulation.speed, axle_spacing=spacing)
    residual = lowpass(time, residual, 45.0)
    # Front axle enters the bridge until the rear axle leaves it.
    enter = -simulation.axle_position[0, 0] / simulation.speed
    leave = (30.0 - simulation.axle_position[0, 1]) / simulation.speed
    crossing = (time >= enter) & (time <= leave)
    peaks = identify_frequencies(time[crossing], residual[crossing], count=3, fmin=1.0, fmax=45.0)
    print("bridge FE frequencies (Hz):        ", np.round(simulation.bridge_frequencies[:3], 2))
    print("peaks of the estimated residual (Hz):", np.round(peaks, 2))
    print(f"per-wheel relative RMS error: {[round(100 * e, 2) for e in outcome.metrics['relative_rms_error']]} %")


if __name__ == "__main__":
    main()
