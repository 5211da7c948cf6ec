"""Simulation: the MuJoCo world, terrains, robots, faults (the lowest layer).

Importing it pins numpy's BLAS kernel first (sim.blas), before numpy is loaded.
"""

from sim.blas import pin as _pin_blas

_pin_blas()
