"""The model itself: state, grid, particles, the half-step's kernels and the momentum solvers."""
