"""The performance index J of a simulated manoeuvre, its terms and derivatives
(`_performance.py`, `_sensitivity.py`), the objective that wraps it for a `Problem`
(`_objective.py`), and the starting point of a user's spacecraft (gains, calibrated
weights)."""
