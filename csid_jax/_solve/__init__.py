"""The solve, for any registered model: the diffrax solve and the trajectory
(`_simulate.py`), the discrete adjoint, the stiffness diagnosis of a failed solve, and
the slew check's common result. It reaches a model only through the protocol
(`csid_jax._model`)."""
