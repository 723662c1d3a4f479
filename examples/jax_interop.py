"""J in your own JAX code: vmap over designs, forward mode, dJ/d(a Scenario field), and
your own optax loop over the gains.

    python examples/jax_interop.py [--quick]

`csid_jax.performance_index(gamma, scenario)` is a pure JAX function of the design
variables (`scenario.design`: the section areas, then the gains) and of every float of
the Scenario, so JAX's transformations compose with it.
`--quick` shortens the manoeuvre and the loop (a smoke run for the tests).
It calls `cj.configure_cpu()` first, before any JAX computation, as every script should
(about 3x faster J on a CPU).
"""

import argparse

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optax

import csid_jax as cj


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python examples/jax_interop.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--quick", action="store_true", help="short manoeuvre, 3 optax steps (smoke run)"
    )
    args = parser.parse_args(argv)
    cj.configure_cpu()

    scenario = cj.Scenario(t_final=60.0, slew_time=30.0) if args.quick else cj.Scenario()
    gamma = cj.initial_design("uniform")  # the section areas xi_1..xi_n, then G1..G4
    layout = scenario.design  # names the parts of gamma: areas, gains, their units

    # vmap: J of several designs in one compiled call (here, the beam thickened 0.8-1.2x).
    designs = jnp.stack(
        [layout.join(layout.areas(gamma) * s, layout.gains(gamma)) for s in (0.8, 1.0, 1.2)]
    )
    print(
        "J over designs:",
        jax.jit(jax.vmap(cj.performance_index, in_axes=(0, None)))(designs, scenario),
    )

    # Forward mode: a directional derivative of J along a change of all four gains. The
    # default adjoint is reverse mode; forward mode needs diffrax.ForwardMode().
    def J_forward(g):
        return cj.performance_index(g, scenario, adjoint=diffrax.ForwardMode())

    direction = layout.join(
        jnp.zeros(layout.n_sections), layout.gains(gamma)
    )  # d/ds J(G (1 + s)) at s = 0
    value, slope = jax.jit(jax.jvp, static_argnums=0)(J_forward, (gamma,), (direction,))
    print(f"J = {value:.6g}; dJ/ds along G (1 + s): {slope:.6g}")

    # dJ/d(scenario field): every float of a Scenario is a leaf. Here the hub inertia
    # (kg m^2) and the orbit radius (m): differentiate a function of those values.
    def J_of(hub_inertia, orbit_radius):
        changed = eqx.tree_at(
            lambda s: (s.hub_inertia, s.orbit_radius), scenario, (hub_inertia, orbit_radius)
        )
        return cj.performance_index(gamma, changed)

    d_inertia, d_radius = jax.jit(jax.grad(J_of, argnums=(0, 1)))(
        scenario.hub_inertia, scenario.orbit_radius
    )
    print(
        f"dJ/d(hub inertia) = {d_inertia:.4g} per kg m^2; dJ/d(orbit radius) = {d_radius:.4g} per m"
    )

    # Your own optimizer: optax Adam on log G with the areas fixed (log keeps gains > 0).
    areas = layout.areas(gamma)

    def loss(log_gains):
        return cj.performance_index(layout.join(areas, jnp.exp(log_gains)), scenario)

    optimizer = optax.adam(0.05)
    log_gains = jnp.log(layout.gains(gamma))
    state = optimizer.init(log_gains)

    @jax.jit
    def step(log_gains, state):
        value, grad = jax.value_and_grad(loss)(log_gains)
        updates, state = optimizer.update(grad, state)
        return optax.apply_updates(log_gains, updates), state, value

    for i in range(3 if args.quick else 40):
        log_gains, state, value = step(log_gains, state)
        print(f"optax step {i:2d}: J = {value:.6g}")
    print(f"final J = {loss(log_gains):.6g}; gains G1..G4 = {jnp.exp(log_gains)}")


if __name__ == "__main__":
    main()
