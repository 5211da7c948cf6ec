import sim  # noqa: F401  (first: it pins numpy's BLAS kernel, sim.blas)
