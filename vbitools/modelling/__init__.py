"""The vehicle model with the contact-point acceleration as input: its state space, discretisation, observability and symbolic derivation."""
