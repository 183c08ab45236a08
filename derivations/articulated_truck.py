"""Tractor-semitrailer (two bodies hinged at the fifth wheel, five axles): derivation and proofs.

Run:  python derivations/articulated_truck.py   (exit status 1 if an identity fails; ~20 s)

The generic description of examples/articulated_truck.toml (the
tractor-semitrailer preset) has one symbol per component.  Proves:
  the hinged m_v, k_v, c_v equal the Hessians of the kinetic energy, the
  potential energy and the Rayleigh dissipation written independently, with
  the trailer's heave eliminated by the pin constraint
  z_trailer = z_tractor + a_tractor th_tractor - a_trailer th_trailer
  (Lagrange's equations of the constrained system);
  K, C and Psi vanish on the three rigid modes N (heave and the two
  pitches) and L N = 0;
  A_c, B_c, G, J are free of epsilon (the limit epsilon -> 0 exists);
  at the preset's values (exact rationals): V^T M N = 0 and L V = I, the
  rank of K is n + p - 3, and the transfer function equals the independent
  base-excitation derivation (50-digit arithmetic, two frequencies).
"""

from pathlib import Path

import sympy as sp
from _proofs import check, check_transfer_against_base_excitation, finish, free_of, prove, show

from vbitools.pipeline.scenario import load_scenario
from vbitools.modelling.symbolic import CONTACT_MASS, derive_contact_point_model, parameter_values

description = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "articulated_truck.toml"
                            ).vehicle_description()
model = derive_contact_point_model(description)
sv = model.vehicle
print(model.route_note)
for name in ("W_v", "rigid_modes"):
    show(name, getattr(model, name))
symbol = {s.name: s for s in sv.parameters}

# Lagrange's equations of the constrained system, written without vbitools' assembly.
z1, t1, t2 = sp.symbols("z_tractor theta_tractor theta_trailer")
w = sp.symbols("w0:5")
q = [z1, t1, t2, *w]
z2 = z1 + symbol["a_hinge0_tractor"] * t1 - symbol["a_hinge0_trailer"] * t2     # the pin joint
bodies = {"tractor": (z1, t1), "trailer": (z2, t2)}
carrier = ["tractor", "tractor", "trailer", "trailer", "trailer"]
kinetic = (symbol["m_tractor"] * z1**2 + symbol["I_tractor"] * t1**2 + symbol["m_trailer"] * z2**2
           + symbol["I_trailer"] * t2**2 + sum(symbol[f"m_axle{i}"] * w[i]**2 for i in range(5))) / 2
potential, dissipation = 0, 0
for i in range(5):
    heave, pitch = bodies[carrier[i]]
    stretch = heave + symbol[f"a_suspension{i}"] * pitch - w[i]                   # body point minus axle
    potential += symbol[f"k_suspension{i}"] * stretch**2 / 2
    dissipation += symbol[f"c_suspension{i}"] * stretch**2 / 2
prove("m_v = Hessian of the kinetic energy (trailer heave from the pin)",
      sp.hessian(kinetic, q) - sp.Matrix(sv.mass_matrix), how="expand")
prove("k_v = Hessian of the suspension potential energy", sp.hessian(potential, q) - sp.Matrix(sv.stiffness_matrix),
      how="expand")
prove("c_v = Hessian of the Rayleigh dissipation", sp.hessian(dissipation, q) - sp.Matrix(sv.damping_matrix),
      how="expand")

N, L, M = model.rigid_modes, model.left_inverse, model.M
check("three rigid modes (heave, tractor pitch, trailer pitch)", N.shape[1] == 3)
prove("K N = 0, C N = 0, Psi N = 0", sp.Matrix.vstack(model.K * N, model.C * N, sp.Matrix(sv.elongation_matrix) * N),
      how="cancel")
prove("L N = 0", L * N, how="cancel")
check("A_c, B_c, G, J do not contain epsilon: the limit epsilon -> 0 exists", free_of(model, CONTACT_MASS))

values = {s: sp.nsimplify(v) for s, v in parameter_values(description).items()}
exact = {**values, CONTACT_MASS: sp.Rational(1, 1000)}
V = model.basis.xreplace(exact)
prove("V^T M N = 0 (preset values, exact)", V.T * M.xreplace(exact) * N.xreplace(exact), how="cancel")
prove("L V = I (preset values, exact)", L.xreplace(exact) * V - sp.eye(V.shape[1]), how="cancel")
size = sv.n_dofs + sv.n_axles
check(f"rank K = n + p - 3 = {size - 3} (preset values, exact)", model.K.xreplace(exact).rank() == size - 3)
check_transfer_against_base_excitation(model, values, label=", preset values")
finish()
