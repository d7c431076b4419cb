"""fiberpipe: simulations of Brownian rigid spherocylinders and linked spherocylinders (after Chen 2020)."""

__version__ = "0.1.0"
