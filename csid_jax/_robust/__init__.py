"""Robust design: sampled spacecraft (`Uncertainty`, `ScenarioSamples`) and the
objectives of their J under `jax.vmap` (mean, mean + k std, CVaR, a chance constraint)."""
