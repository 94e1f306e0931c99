# Newmark incremental-iterative solver (paper Section 5).
time_step_s: 1.0e-3      # paper: 0.001 s
n_modes: 12              # paper: first 12 modes
tolerance: 1.0e-3        # Eq. 43 unbalanced-force norm (paper units: N, V, N/m)
max_iterations: 30       # a step still unbalanced after this many is reported as not converged
