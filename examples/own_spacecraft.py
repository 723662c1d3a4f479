"""Your own spacecraft: from physical inputs to an optimized design and its plots.

    python examples/own_spacecraft.py [--quick] [--out DIR]

A 300 kg hub with a 30 m beam slews 90 degrees in a 500 km orbit (the same spacecraft as
examples/scenarios/heavy_long.toml). The steps: build the Scenario from physical inputs,
choose the reference that performs the commanded slew for every design, start where
`cj.starting_point` starts (the paper's gains carried over, the weights of J recalibrated),
optimize the section areas and the gains under the box constraints (the paper's CU set), print
the design in physical units and where its slew ends, and plot the manoeuvre before and
after. `--quick` shortens the manoeuvre and stops after 2 iterations (a smoke run for the
tests); the README gives the full run's time.
"""

import argparse
import math
from pathlib import Path

import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt

import csid_jax as cj


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python examples/own_spacecraft.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--quick", action="store_true", help="short manoeuvre, 2 iterations (smoke run)"
    )
    parser.add_argument(
        "--out", default="own_spacecraft", help="folder for the plot (default: %(default)s)"
    )
    args = parser.parse_args(argv)
    cj.configure_cpu()  # before any JAX computation: ~3x faster J on a CPU

    # 1. The spacecraft, in SI units and radians. The orbit: circular, 500 km above the
    #    Earth's equatorial radius (orbit_radius = cj.EARTH_RADIUS + altitude). Signs:
    #    theta0 is the beam's angle from the local vertical (outward), positive
    #    counter-clockwise about the orbit normal, i.e. toward the orbital motion;
    #    slew_angle is the change of the reference attitude, so the reference ends at
    #    theta0 + slew_angle (here: from along-track to the local vertical).
    slew_time, t_final = (20.0, 40.0) if args.quick else (90.0, 270.0)
    scenario = cj.Scenario.at_altitude(
        500e3,
        hub_mass=300.0,  # kg
        hub_inertia=325.0,  # kg m^2 about the orbit normal
        beam_length=30.0,  # m; areas and material nominal: 6.0 kg at xi = 1
        theta0=math.pi / 2,  # rad
        slew_angle=-math.pi / 2,  # rad: 90 degrees toward the local vertical
        slew_time=slew_time,  # s, the bang-bang reference torque's duration
        t_final=t_final,  # s, the end of J's integral
        # The reference. As in the paper, Scenario() turns every design with the same
        # torque, fitted to the uniform beam, so a design with another inertia is slewed
        # more or less than commanded and J does not charge it. "design" fits the torque
        # to each design's own rigid inertia: every design performs the commanded slew.
        reference="design",
    )

    # 2. The starting point, as `cj.starting_point` (and `--scenario` in the sweep) does
    #    it: uniform areas; the paper's gains carried over by what they do (the rigid
    #    closed loop's frequency x slew time and damping ratio, the damping the tip force
    #    adds to the first bending mode); the weights of J recalibrated there (each term
    #    111.73 / 3; the paper's weights balance the terms on its spacecraft only). Keep
    #    the weights for the whole optimization.
    print(
        "with the paper's weights:",
        cj.cost_breakdown(
            jnp.concatenate([jnp.ones(scenario.n_sections), cj.starting_gains(scenario)]), scenario
        ),
        sep="\n",
    )
    scenario, gamma0 = cj.starting_point(scenario)
    layout = scenario.design  # names the parts of gamma0: the areas, then the gains
    gains = zip(layout.gain_names, layout.gains(gamma0).tolist(), layout.gain_units, strict=True)
    print("starting gains:", ", ".join(f"{name} = {g:.4g} {unit}" for name, g, unit in gains))
    print(
        f"weights: w_q = {float(scenario.w_q):.4g}, w_r = {float(scenario.w_r):.4g}, w_s = {float(scenario.w_s):.4g}"
    )
    print("recalibrated:", cj.cost_breakdown(gamma0, scenario), sep="\n")

    # 3. Optimize under CU: 0.5 <= xi <= 1.5, mass free; gains free (in log variables).
    problem = cj.Problem(scenario, cj.ConstraintSet("CU"))
    record = cj.minimize(
        problem,
        cj.ProjectedGaussNewton(),
        layout.to_scaled(gamma0),
        max_iter=2 if args.quick else 200,
        gtol=1e-3,
        verbose=True,
    )
    print(record)  # J, the design in physical units, the stop reason, the counts, the slew

    # 4. Before and after; the summary of the record says where the rigid reference ends
    #    against the commanded attitude (a warning above a 2 % miss).
    before, after = cj.simulate(gamma0, scenario), cj.simulate(jnp.asarray(record.gamma), scenario)
    print("after:", after, sep="\n")
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for trajectory, label in [(before, "start"), (after, "optimized")]:
        axes[0].plot(trajectory.t, jnp.degrees(trajectory.theta), label=label)
        axes[1].plot(trajectory.t, trajectory.tip_deflection, label=label)
        axes[2].plot(trajectory.t, trajectory.torque, label=label)
    axes[0].plot(before.t, jnp.degrees(before.theta_ref), "k--", lw=0.8, label="rigid reference")
    axes[0].set_ylabel("attitude Theta (deg)")
    axes[1].set_ylabel("tip deflection (m)")
    axes[2].set_ylabel("hub torque (N m)")
    axes[2].set_xlabel("time (s)")
    axes[0].legend()
    fig.tight_layout()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "manoeuvre.png", dpi=120)
    print(f"wrote {out / 'manoeuvre.png'}")


if __name__ == "__main__":
    main()
