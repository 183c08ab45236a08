"""Generic linear lumped vehicle models and the presets used in vbitools.

A vehicle is a set of rigid bodies (heave, optionally pitch), axles (point
masses with a heave DOF), suspensions (parallel spring and dashpot between a
body point and an axle), tyres (parallel spring and dashpot between an
axle, or a body point, and the contact point on the road) and hinges (pin
joints between bodies: a fifth wheel, a walking-beam trunnion).  The function
:func:`assemble_vehicle` turns such a description into a
:class:`VehicleModel`, which holds the matrices of the vehicle equation of
motion (Eq. 1 of the contact-point estimation paper)

.. math::

    \\mathbf{m}_v \\ddot{\\mathbf{u}}_v + \\mathbf{c}_v \\dot{\\mathbf{u}}_v
    + \\mathbf{k}_v \\mathbf{u}_v - \\mathbf{W}_v \\boldsymbol{\\lambda}
    = \\mathbf{f}_v,
    \\qquad
    \\lambda_i = k_{\\lambda,i}(u_{cp,i} - u_{w,i})
    + c_{\\lambda,i}(\\dot u_{cp,i} - \\dot u_{w,i}),
    \\qquad
    \\mathbf{u}_w = \\mathbf{W}_v^T \\mathbf{u}_v .

Sign conventions
----------------
* Vertical displacements are positive upward and measured from the static
  equilibrium of the vehicle on a rigid flat road.
* Pitch is positive when the FRONT of the body rises: a body point ``a``
  metres in front of the centre of gravity moves by ``heave + a * pitch``.
* A suspension elongation is positive when the suspension is extended:
  ``elongation = Psi @ [u_v; u_cp]``.
* Contact forces are compression-positive (``lambda_i > 0`` pushes the
  vehicle up).
* Axle 0 is the front axle; ``axle_offsets`` are distances behind it.

References
----------
.. [1] "A generalized contact point response estimation via on-board
   sensing" (the paper vbitools implements): Eqs. 1 and 5, §4.1 (sprung
   mass) and §4.2, Table 1 (two-axle truck).
.. [2] M. W. Sayers, T. D. Gillespie and C. A. V. Queiroz, "The International
   Road Roughness Experiment: establishing correlation and a calibration
   standard for measurements", World Bank Technical Paper 45, 1986; and
   M. W. Sayers, "On the calculation of International Roughness Index from
   longitudinal road profile", Transportation Research Record 1501, 1995
   (Golden Car parameters of the quarter-car preset).
.. [3] D. Cantero, VBI_DC_v2019 vehicle-bridge interaction scripts: the
   "Truck 2-3" example inputs of ``A01_VBI_input_and_run.m`` in the public
   repository github.com/rakehsaleem/VBI_BridgeProject (tractor-semitrailer
   preset).
"""

from vbitools.physics.vehicles.assembly import VehicleDescription, VehicleLayout, assemble_vehicle, vehicle_layout
from vbitools.physics.vehicles.components import PLAUSIBLE_RANGES, Axle, Body, Hinge, Suspension, Tyre
from vbitools.physics.vehicles.model import VehicleModel
from vbitools.physics.vehicles.presets import (
    GOLDEN_CAR_RATIOS,
    PRESET_DESCRIPTIONS,
    PRESETS,
    moving_force,
    quarter_car,
    sprung_mass,
    three_axle,
    three_axle_walking_beam,
    three_axle_walking_beam_description,
    tractor_semitrailer,
    tractor_semitrailer_description,
    two_axle,
    vehicle_from_preset,
)

__all__ = [
    "Body",
    "Axle",
    "Suspension",
    "Tyre",
    "Hinge",
    "VehicleModel",
    "VehicleDescription",
    "VehicleLayout",
    "vehicle_layout",
    "assemble_vehicle",
    "moving_force",
    "sprung_mass",
    "quarter_car",
    "two_axle",
    "three_axle",
    "tractor_semitrailer",
    "tractor_semitrailer_description",
    "three_axle_walking_beam",
    "three_axle_walking_beam_description",
    "PRESETS",
    "PRESET_DESCRIPTIONS",
    "vehicle_from_preset",
    "GOLDEN_CAR_RATIOS",
    "PLAUSIBLE_RANGES",
]
