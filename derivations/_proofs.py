"""Shared helpers of the derivation scripts: print expressions and prove identities.

Each script calls :func:`prove` for every identity and :func:`finish` at the
end, which exits with status 1 if any identity failed (the tests run the
scripts and check the status).
"""

from __future__ import annotations

import sys
import time

import sympy as sp

__all__ = ["show", "prove", "check", "finish", "free_of", "transfer_function", "base_excitation_transfer",
           "to_mpmath", "base_excitation_transfer_mpmath"]

_FAILURES: list[str] = []


def show(name: str, expression) -> None:
    """Print an expression in plain text and in LaTeX."""
    print(f"{name} =")
    print(sp.pretty(expression, use_unicode=False, wrap_line=False))
    print(f"LaTeX: {name} = {sp.latex(expression)}")
    print()


def _is_zero(expression, how: str) -> bool:
    if how == "expand":
        return sp.expand(expression) == 0
    if how == "cancel":
        # One fraction n/d (together); it is zero exactly when its numerator expands to zero, which
        # is cheaper to decide than cancelling the common factors of n and d first.
        numerator, _ = sp.fraction(sp.together(expression))
        return sp.expand(numerator) == 0
    if how == "algebraic":
        # A constant built from rationals and radicals is an algebraic number; it is zero
        # exactly when its minimal polynomial over the rationals is x itself.
        return sp.minimal_polynomial(expression, sp.Dummy("x")).is_Symbol
    return sp.simplify(expression) == 0


def prove(label: str, difference, *, how: str = "simplify") -> bool:
    """Prove that ``difference`` (a scalar or a matrix) is identically zero.

    ``how`` is the SymPy reduction used: ``"simplify"`` (sympy.simplify),
    ``"cancel"`` (rational functions), ``"expand"`` (polynomials) or
    ``"algebraic"`` (constants in radicals: the minimal polynomial, an exact
    test that is much faster than simplification there).
    """
    start = time.perf_counter()
    entries = list(difference) if isinstance(difference, sp.MatrixBase) else [difference]
    ok = all(_is_zero(entry, how) for entry in entries)
    status = "PROVED" if ok else "FAILED"
    print(f"[{status}] {label} ({how}, {time.perf_counter() - start:.2f} s)")
    if not ok:
        _FAILURES.append(label)
    return ok


def check(label: str, condition: bool) -> bool:
    """Record a structural fact (a plain boolean, e.g. a symbol is absent)."""
    status = "PROVED" if condition else "FAILED"
    print(f"[{status}] {label}")
    if not condition:
        _FAILURES.append(label)
    return bool(condition)


def free_of(model, symbol) -> bool:
    """True if none of A_c, B_c, G, J contains ``symbol``."""
    return all(symbol not in matrix.free_symbols for matrix in model.matrices().values())


def finish() -> None:
    """Exit with status 1 if any identity failed, else 0."""
    if _FAILURES:
        print(f"{len(_FAILURES)} identity(ies) FAILED: {', '.join(_FAILURES)}")
        sys.exit(1)
    print("all identities proved")
    sys.exit(0)


def transfer_function(model, s):
    """G (s I - A_c)^-1 B_c + J of a SymbolicContactPointModel, by solving a linear system."""
    size = model.A_c.shape[0]
    return model.G * (s * sp.eye(size) - model.A_c).LUsolve(model.B_c) + model.J


def vehicle_impedance(sv, s, values=None):
    """s^2 m_v + s (c_v + W_v c_t W_v^T) + k_v + W_v k_t W_v^T: the vehicle on fixed contacts (Eq. 1, 5)."""
    values = values or {}

    def matrix(value):
        return sp.Matrix(value).subs(values)

    W_v = matrix(sv.contact_matrix)
    k_t, c_t = sp.diag(*matrix(sv.tyre_stiffness)), sp.diag(*matrix(sv.tyre_damping))
    return (s**2 * matrix(sv.mass_matrix) + s * (matrix(sv.damping_matrix) + W_v * c_t * W_v.T)
            + matrix(sv.stiffness_matrix) + W_v * k_t * W_v.T)


def base_excitation_transfer(model, s, values=None):
    """Independent transfer function of the vehicle on prescribed contact motion.

    Laplace transform of Eq. 1 with the contact displacements prescribed,
    u_cp = a_cp / s^2:  (s^2 m_v + s c + k) U_v = W_v (k_t + s c_t) U_cp with
    c, k the couplings of the vehicle on the ground.  Outputs: H s^2 U_v for
    the accelerations and S Psi [U_v; U_cp] for the elongations.  ``values``
    (symbol -> number) are substituted before solving.
    """
    sv = model.vehicle
    values = values or {}

    def matrix(value):
        return sp.Matrix(value).subs(values)

    W_v = matrix(sv.contact_matrix)
    k_t, c_t = sp.diag(*matrix(sv.tyre_stiffness)), sp.diag(*matrix(sv.tyre_damping))
    impedance = vehicle_impedance(sv, s, values)
    displacement_per_contact = impedance.LUsolve(W_v * (k_t + s * c_t))      # U_v per U_cp
    rows = []
    for name in model.accelerations:
        rows.append(displacement_per_contact[sv.dof_names.index(name), :])    # s^2 U_v / (s^2 U_cp)
    Psi = matrix(sv.elongation_matrix)
    coordinates = displacement_per_contact.col_join(sp.eye(sv.n_axles)) / s**2
    for name in model.elongations:
        rows.append((Psi[sv.suspension_names.index(name), :] * coordinates))
    return sp.Matrix.vstack(*rows)


def to_mpmath(matrix, values) -> "mpmath.matrix":
    """A real symbolic matrix with ``values`` substituted, as an mpmath matrix (current precision)."""
    import mpmath

    numbers = sp.Matrix(matrix).xreplace({key: sp.sympify(value) for key, value in values.items()})   # exact, fast
    return mpmath.matrix([[mpmath.mpf(sp.Rational(entry).p) / sp.Rational(entry).q for entry in row]
                          for row in numbers.tolist()])


def base_excitation_transfer_mpmath(model, point: complex, values):
    """:func:`base_excitation_transfer` at one complex frequency, in mpmath arithmetic."""
    import mpmath

    sv = model.vehicle
    s = mpmath.mpc(point)
    W_v = to_mpmath(sv.contact_matrix, values)
    k_t = mpmath.diag([to_mpmath(sv.tyre_stiffness, values)[i] for i in range(sv.n_axles)])
    c_t = mpmath.diag([to_mpmath(sv.tyre_damping, values)[i] for i in range(sv.n_axles)])
    impedance = (s**2 * to_mpmath(sv.mass_matrix, values)
                 + s * (to_mpmath(sv.damping_matrix, values) + W_v * c_t * W_v.T)
                 + to_mpmath(sv.stiffness_matrix, values) + W_v * k_t * W_v.T)
    per_contact = mpmath.inverse(impedance) * (W_v * (k_t + s * c_t))
    Psi = to_mpmath(sv.elongation_matrix, values)
    coordinates = mpmath.matrix(sv.n_dofs + sv.n_axles, sv.n_axles)
    for i in range(sv.n_dofs):
        for j in range(sv.n_axles):
            coordinates[i, j] = per_contact[i, j] / s**2
    for j in range(sv.n_axles):
        coordinates[sv.n_dofs + j, j] = 1 / s**2
    rows = [[per_contact[sv.dof_names.index(name), j] for j in range(sv.n_axles)] for name in model.accelerations]
    elongations = Psi * coordinates
    rows += [[elongations[sv.suspension_names.index(name), j] for j in range(sv.n_axles)]
             for name in model.elongations]
    return mpmath.matrix(rows)


def check_transfer_against_base_excitation(model, values, *, points=(7j, 3 + 40j), label: str = "") -> None:
    """Check G (sI - A_c)^-1 B_c + J against :func:`base_excitation_transfer_mpmath` in 50 digits.

    At each complex frequency of ``points``, with ``values`` substituted; the
    relative 1-norm difference must be below 1e-30.
    """
    import mpmath

    mpmath.mp.dps = 50
    m_f = model.A_c.shape[0] // 2
    numeric = {name: to_mpmath(matrix, values) for name, matrix in model.matrices().items()}
    for point in points:
        shifted = mpmath.mpc(point) * mpmath.eye(2 * m_f) - numeric["A_c"]
        derived = numeric["G"] * (mpmath.inverse(shifted) * numeric["B_c"]) + numeric["J"]
        independent = base_excitation_transfer_mpmath(model, point, values)
        error, scale = mpmath.mnorm(derived - independent, 1), mpmath.mnorm(independent, 1)
        check(f"transfer function = base excitation at s = {point} (50 digits{label}): "
              f"relative difference {float(error / scale):.1e} < 1e-30", error < 1e-30 * scale)
