"""Quarter car: closed-form mass-normalised modes and the contact-point model; proofs.

Run:  python derivations/quarter_car.py   (exit status 1 if an identity fails)

The modified quarter car (body, axle, contact) has one rigid mode and two
flexible modes; the 2x2 reduced eigenproblem is solved in closed form with
the quadratic formula (route "modal").  Proves:
  Phi^T M Phi = I and Phi^T K Phi diagonal (checked at exact rational
  parameter values, where each entry is an algebraic number whose minimal
  polynomial decides exactly whether it is zero),
  the basis route is free of epsilon and its A_c is the clamped quarter car,
  the basis-route transfer functions equal the independent base-excitation
  derivation, and the modal route agrees with the basis route.
"""

import sympy as sp
from _proofs import base_excitation_transfer, check, finish, free_of, prove, show, transfer_function

from vbitools.modelling.symbolic import CONTACT_MASS, derive_contact_point_model

modal = derive_contact_point_model("quarter-car", route="modal")
basis = derive_contact_point_model("quarter-car", route="basis")
m_b, m_w, k_s, c_s, k_t, c_t = basis.vehicle.parameters
eps = CONTACT_MASS
s = sp.Symbol("s")

show("W_v", basis.W_v)
show("Phi (closed form, modal route)", modal.Phi)
for name in ("A_c", "B_c", "G", "J"):
    show(f"{name} (basis route)", getattr(basis, name))

# Exact rational parameter values (Golden Car ratios times 250 kg) for the radical-laden modal route.
point = {m_b: 250, m_w: sp.Rational(75, 2), k_s: 15825, c_s: 1500, k_t: 163250, c_t: 10, eps: sp.Rational(1, 1000)}
Phi = sp.Matrix(modal.Phi).subs(point)
M, K = sp.Matrix(modal.M).subs(point), sp.Matrix(modal.K).subs(point)
prove("Phi^T M Phi = I (exact, at rational values)", Phi.T * M * Phi - sp.eye(3), how="algebraic")
modal_stiffness = Phi.T * K * Phi
prove("Phi^T K Phi is diagonal (exact, at rational values)",
      sp.Matrix([modal_stiffness[i, j] for i in range(3) for j in range(3) if i != j]), how="algebraic")
check("basis route: A_c, B_c, G, J do not contain epsilon", free_of(basis, eps))
clamped_stiffness = sp.Matrix([[k_s, -k_s], [-k_s, k_s + k_t]])
clamped_damping = sp.Matrix([[c_s, -c_s], [-c_s, c_s + c_t]])
mass = sp.diag(m_b, m_w)
prove("A_c = [[0, I], [-m_v^-1 k_clamped, -m_v^-1 c_clamped]] (vehicle on fixed contacts)",
      basis.A_c - sp.Matrix(sp.BlockMatrix([[sp.zeros(2), sp.eye(2)],
                                            [-mass.inv() * clamped_stiffness, -mass.inv() * clamped_damping]]).as_explicit()),
      how="cancel")
transfer = transfer_function(basis, s)
prove("transfer function = base excitation (independent derivation)", transfer - base_excitation_transfer(basis, s),
      how="cancel")
frequency = 7 * sp.I
# xreplace: the values put in as they are (subs would try to simplify the radicals on the way, 2x slower).
exact_point = {symbol: sp.S(value) for symbol, value in point.items()}
numeric = {name: sp.Matrix(matrix).xreplace(exact_point).evalf(50) for name, matrix in modal.matrices().items()}
modal_transfer = numeric["G"] * (frequency * sp.eye(4) - numeric["A_c"]).LUsolve(numeric["B_c"]) + numeric["J"]
basis_transfer = transfer.subs(point).subs(s, frequency).evalf(50)
check("modal route transfer = basis route transfer at s = 7i (50-digit arithmetic, |difference| < 1e-35)",
      max(abs(complex(e)) for e in (modal_transfer - basis_transfer).evalf(50)) < 1e-35)
finish()
