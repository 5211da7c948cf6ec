"""Shared test set-up: import sim first, which pins numpy's BLAS kernel (sim.blas)."""

import sim  # noqa: F401
