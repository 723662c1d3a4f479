"""[`csid_jax.OptaxProjected`][]: any optax gradient transform followed by the projection."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._arguments import check_positive
from .._problem._problem import Problem
from ._line_search import retry_halving
from ._optimizer import AbstractOptimizer, StopReason, floats


@dataclasses.dataclass
class OptaxProjected(AbstractOptimizer):
    """An optax gradient transform (default Adam) followed by the projection.

    Steps are accepted unconditionally (optax's convention); a failed simulation
    rejects the step and halves all later updates. The state holds the transform's
    state as the list of its leaves (`"opt_state"`).
    """

    learning_rate: float = 0.02
    transform: str = "adam"
    name: str = "adam"

    def __post_init__(self):
        check_positive(self, "learning_rate")
        if not (isinstance(self.transform, str) and callable(getattr(optax, self.transform, None))):
            raise ValueError(
                f"OptaxProjected.transform must name an optax optimizer taking a learning rate, such as "
                f"'adam' or 'sgd', got {self.transform!r}."
            )

    def _optimizer(self):
        return getattr(optax, self.transform)(self.learning_rate)

    def evaluate(self, problem: Problem, z) -> tuple:
        """`problem.value_and_grad(z)`."""
        return problem.value_and_grad(z)

    def init(self, problem: Problem, z, f, g) -> dict:
        opt_state = self._optimizer().init(jnp.asarray(z))
        leaves = jax.tree_util.tree_leaves(opt_state)
        return {
            "z": floats(z),
            "f": f,
            "g": floats(g),
            "scale": 1.0,
            "opt_state": [np.asarray(x).tolist() for x in leaves],
        }

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        opt = self._optimizer()
        z, g = np.array(state["z"]), np.array(state["g"])
        treedef = jax.tree_util.tree_structure(opt.init(jnp.asarray(z)))
        template = jax.tree_util.tree_leaves(opt.init(jnp.asarray(z)))
        leaves = [jnp.asarray(v, dtype=t.dtype) for v, t in zip(state["opt_state"], template)]
        opt_state = jax.tree_util.tree_unflatten(treedef, leaves)
        updates, opt_state = opt.update(jnp.asarray(g), opt_state, jnp.asarray(z))
        retried = retry_halving(
            problem, lambda scale: z + scale * np.asarray(updates), state["scale"]
        )
        if not isinstance(retried, tuple):
            return state, retried
        trial, f_new, g_new, scale = retried
        return {
            "z": floats(trial),
            "f": f_new,
            "g": floats(g_new),
            "scale": scale,
            "opt_state": [np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(opt_state)],
        }, None
