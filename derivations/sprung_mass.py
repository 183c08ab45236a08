"""Sprung mass (paper §4.1): closed-form modes and the contact-point model; proofs.

Run:  python derivations/sprung_mass.py   (exit status 1 if an identity fails)

Proves, for every contact mass epsilon > 0:
  Phi^T M Phi = I, Phi Phi^T = M^-1 (mass normalisation, Eqs. 9, 16),
  I_flex Lambda_flex = -k/m and I_flex Z_flex = -c/m (the contact mass cancels, docs/model.md),
  A_c = [[0, 1], [-k/m, -c/m]] (Eq. 23),
  the transfer functions equal the classical base excitation ones,
  a_body / a_cp = (c s + k) / (m s^2 + c s + k),
  elongation / a_cp = -m / (m s^2 + c s + k),
  and the eigenvector-free basis route gives the same transfer functions.
"""

import sympy as sp
from _proofs import base_excitation_transfer, check, finish, free_of, prove, show, transfer_function

from vbitools.modelling.symbolic import CONTACT_MASS, derive_contact_point_model

model = derive_contact_point_model("sprung-mass", route="modal")
m, k, c = model.vehicle.parameters
eps = CONTACT_MASS
s = sp.Symbol("s")

for name in ("W_v", "M", "K", "C", "Phi", "Lambda_flex", "Z_flex", "I_flex", "I_mod", "A_c", "B_c", "G", "J"):
    show(name, getattr(model, name))

Phi = sp.Matrix(model.Phi)
prove("Phi^T M Phi = I", Phi.T * model.M * Phi - sp.eye(2))
prove("Phi Phi^T = M^-1", Phi * Phi.T - model.M.inv())
prove("K Phi_rigid = 0 (rigid mode)", model.K * Phi[:, 0])
prove("I_flex Lambda_flex = -k/m for every epsilon", model.I_flex * model.Lambda_flex - sp.Matrix([[-k / m]]))
prove("I_flex Z_flex = -c/m for every epsilon", model.I_flex * model.Z_flex - sp.Matrix([[-c / m]]))
prove("A_c = [[0, 1], [-k/m, -c/m]]", model.A_c - sp.Matrix([[0, 1], [-k / m, -c / m]]))
transfer = transfer_function(model, s)
prove("body acceleration / a_cp = (c s + k)/(m s^2 + c s + k)", transfer[0, 0] - (c * s + k) / (m * s**2 + c * s + k))
prove("elongation / a_cp = -m/(m s^2 + c s + k)", transfer[1, 0] + m / (m * s**2 + c * s + k))
prove("transfer function = base excitation (independent derivation)", transfer - base_excitation_transfer(model, s))
basis = derive_contact_point_model("sprung-mass", route="basis")
show("A_c (basis route)", basis.A_c)
show("B_c (basis route)", basis.B_c)
show("G (basis route)", basis.G)
check("basis route: A_c, B_c, G, J do not contain epsilon", free_of(basis, eps))
prove("basis route transfer function = modal route", transfer_function(basis, s) - transfer)
finish()
