"""Independent peers of csid_jax's model, for cross-checks and speed baselines.

- `numpy_peer`: the model in NumPy and SciPy (`solve_ivp`, finite-difference gradients);
- `casadi_model` (with `casadi_beam`, `casadi_dynamics`): the model in CasADi with CVODES
    and its adjoint sensitivities; `casadi_ipopt`: IPOPT on it, or on csid_jax's J;
- `parameters`: the one table of scenario numbers both peers run on.

The peers share no code with csid_jax: only plain numbers. Importing this package
imports nothing heavy; the CasADi modules need `casadi` (the `benchmarks` extra).
"""
