"""vbitools: drive-by bridge monitoring.

Simulate a vehicle crossing a bridge, model the vehicle with the
contact-point acceleration as input, and estimate that acceleration from
on-board sensors only (augmented Kalman filter and smoother).

The most used names are available here and load their module on first use
(PEP 562), so ``import vbitools`` stays light: it imports neither casadi nor
matplotlib.

>>> import vbitools
>>> scenario = vbitools.load_scenario("paper-two-axle")
>>> scenario["run"]["speed"]
20.0
"""

from importlib import import_module

from vbitools._version import __version__

# public name -> module that defines it
_EXPORTS = {
    "BridgeModel": "vbitools.physics.bridge",
    "Support": "vbitools.physics.bridge",
    "iso8608_road": "vbitools.physics.road",
    "road_from_spec": "vbitools.physics.road",
    "SineRoad": "vbitools.physics.road",
    "SmoothRoad": "vbitools.physics.road",
    "MeasuredRoad": "vbitools.physics.road",
    "VehicleModel": "vbitools.physics.vehicles",
    "vehicle_from_preset": "vbitools.physics.vehicles",
    "RunSettings": "vbitools.simulation.coupled",
    "SimulationResult": "vbitools.simulation.coupled",
    "simulate": "vbitools.simulation.coupled",
    "contact_point_model": "vbitools.modelling.contact_point",
    "discretize": "vbitools.modelling.contact_point",
    "observability": "vbitools.modelling.contact_point",
    "SensorSpec": "vbitools.sensing.sensors",
    "Measurements": "vbitools.sensing.sensors",
    "measure": "vbitools.sensing.sensors",
    "estimate": "vbitools.estimation",
    "EstimationResult": "vbitools.estimation",
    "residual_response": "vbitools.signals.analysis",
    "load_scenario": "vbitools.pipeline.scenario",
    "run_estimation": "vbitools.pipeline.estimate",
    "estimate_recording": "vbitools.pipeline.estimate",
    "read_recording": "vbitools.sensing.recordings",
    "Recording": "vbitools.sensing.recordings",
    "VbitoolsError": "vbitools.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'vbitools' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
