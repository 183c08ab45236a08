"""Two-axle truck (paper §4.2, Table 1): eigenvector-free derivation; proofs.

Run:  python derivations/two_axle.py   (exit status 1 if an identity fails)

The modified two-axle vehicle (body, pitch, axle0, axle1, contact0,
contact1) has two rigid modes (heave, pitch) and four flexible modes whose
eigenvectors have no usable closed form.  The derivation uses the basis V
of the flexible subspace (the M-orthogonal projection of the vehicle
coordinates, see docs/symbolic.md) with the general modal mass
M_eta = V^T M V.  Proves:
  K, C and Psi vanish on the rigid modes N; V^T M N = 0 (V spans the
  M-orthogonal complement); L V = I, L N = 0 and E_S L + N E_R^T = I,
  hence M_eta^-1 V^T = L M^-1 (the closed-form modal-mass inverse);
  the paper's products I_flex Lambda_flex and I_flex Z_flex (Eq. 24 with a
  general modal mass; each factor contains epsilon) equal the
  epsilon-free blocks of A_c;
  the limit epsilon -> 0 of A_c, B_c, G, J exists (they are free of epsilon;
  limit_is_finite also holds) and equals the contact_mass_symbol=False model;
  det(s I - A_c) = det(s^2 m_v + s c + k)/det(m_v) (the poles are those of
  the vehicle on fixed contacts);
  the transfer function equals the independent base-excitation derivation
  (50-digit arithmetic at the Table 1 values, two frequencies).
"""

import sympy as sp
from _proofs import (check, check_transfer_against_base_excitation, finish, free_of, prove, show,
                     vehicle_impedance)

from vbitools.modelling.symbolic import CONTACT_MASS, derive_contact_point_model, limit_is_finite

model = derive_contact_point_model("two-axle")
eps = CONTACT_MASS
s = sp.Symbol("s")
sv = model.vehicle
m_f = len(model.state_names) // 2

for name in ("W_v", "rigid_modes", "left_inverse", "modal_mass_inverse", "A_c", "B_c", "G", "J"):
    show(name, getattr(model, name))

N, V, L, M = model.rigid_modes, model.basis, model.left_inverse, model.M
prove("K N = 0, C N = 0, Psi N = 0", sp.Matrix.vstack(model.K * N, model.C * N, sp.Matrix(sv.elongation_matrix) * N),
      how="cancel")
prove("V^T M N = 0 (V is M-orthogonal to the rigid modes)", V.T * M * N, how="cancel")
prove("L V = I", L * V - sp.eye(m_f), how="cancel")
prove("L N = 0", L * N, how="cancel")
pivots = [i for i in range(N.shape[0]) if list(N.row(i)) in ([1, 0], [0, 1])][-2:]
E_R = sp.eye(N.shape[0]).extract(list(range(N.shape[0])), pivots)
E_S = sp.eye(N.shape[0]).extract(list(range(N.shape[0])), [i for i in range(N.shape[0]) if i not in pivots])
prove("E_S L + N E_R^T = I (so M_eta^-1 V^T = L M^-1)", E_S * L + N * E_R.T - sp.eye(N.shape[0]), how="cancel")
prove("M_eta^-1 = L M^-1 L^T (closed-form modal-mass inverse)",
      model.modal_mass_inverse - L * M.inv() * L.T, how="cancel")
check("Lambda_flex contains epsilon (the factors alone depend on the contact mass)",
      eps in model.Lambda_flex.free_symbols)
prove("I_flex Lambda_flex = lower-left block of A_c (Eq. 23)", model.I_flex * model.Lambda_flex - model.A_c[m_f:, :m_f],
      how="cancel")
prove("I_flex Z_flex = lower-right block of A_c (Eq. 23)", model.I_flex * model.Z_flex - model.A_c[m_f:, m_f:],
      how="cancel")
check("A_c, B_c, G, J do not contain epsilon: the limit epsilon -> 0 exists", free_of(model, eps))
check("limit_is_finite(A_c, B_c, G, J)", all(limit_is_finite(matrix) for matrix in model.matrices().values()))
limit = derive_contact_point_model("two-axle", contact_mass_symbol=False)
prove("model at epsilon -> 0 equals the model for every epsilon",
      sp.Matrix([entry for key in model.matrices() for entry in limit.matrices()[key] - model.matrices()[key]]),
      how="cancel")
impedance = vehicle_impedance(sv, s)
A21, A22 = model.A_c[m_f:, :m_f], model.A_c[m_f:, m_f:]
prove("det(s I - A_c) = det(s^2 m_v + s c + k) / det(m_v)",
      (s**2 * sp.eye(m_f) - s * A22 - A21).det(method="berkowitz")
      - impedance.det(method="berkowitz") / sp.Matrix(sv.mass_matrix).det(), how="cancel")
# Full transfer function against the independent base-excitation derivation, in 50-digit arithmetic
# at the Table 1 values and two complex frequencies (the generic symbolic comparison of the 8-state
# system takes minutes).
table_1 = dict(zip(sv.parameters, [4480, 5520, 800, 710, 798000, 798000, 46420, 46420, 702000, 702000, 1600, 1600,
                                   sp.Rational(26, 10), 3]))
check_transfer_against_base_excitation(model, table_1, label=", Table 1 values")
finish()
