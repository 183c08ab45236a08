"""Three-axle truck: eigenvector-free derivation; proofs (slow: about a minute).

Run:  python derivations/three_axle.py   (exit status 1 if an identity fails)

Three contacts but only two rigid modes (heave, pitch): the third contact's
displacement relative to the line through the first two is a state of the
model.  Proves: K, C, Psi vanish on the rigid modes; V^T M N = 0; the model
is free of the contact mass (the limit eps -> 0 exists);
det(s I - A_c) = s^2 det(s^2 m_v + s c + k)/det(m_v) (the clamped vehicle's
poles plus a double integrator); the transfer function equals the
base-excitation derivation (50-digit arithmetic at the preset values).
"""

import sympy as sp
from _proofs import (check, check_transfer_against_base_excitation, finish, free_of, prove, show,
                     vehicle_impedance)

from vbitools.modelling.symbolic import CONTACT_MASS, derive_contact_point_model, parameter_values

model = derive_contact_point_model("three-axle")
sv = model.vehicle
s = sp.Symbol("s")
m_f = len(model.state_names) // 2
for name in ("rigid_modes", "left_inverse", "A_c", "B_c", "G"):
    show(name, getattr(model, name))
N, V, M = model.rigid_modes, model.basis, model.M
prove("K N = 0, C N = 0, Psi N = 0", sp.Matrix.vstack(model.K * N, model.C * N, sp.Matrix(sv.elongation_matrix) * N),
      how="cancel")
prove("V^T M N = 0", V.T * M * N, how="cancel")
check("A_c, B_c, G, J do not contain epsilon: the limit epsilon -> 0 exists", free_of(model, CONTACT_MASS))
impedance = vehicle_impedance(sv, s)
A21, A22 = model.A_c[m_f:, :m_f], model.A_c[m_f:, m_f:]
prove("det(s I - A_c) = s^2 det(s^2 m_v + s c + k) / det(m_v)",
      (s**2 * sp.eye(m_f) - s * A22 - A21).det(method="berkowitz")
      - s**2 * impedance.det(method="berkowitz") / sp.Matrix(sv.mass_matrix).det(), how="cancel")
values = {symbol: sp.nsimplify(value) for symbol, value in parameter_values("three-axle").items()}
check_transfer_against_base_excitation(model, values)
finish()
