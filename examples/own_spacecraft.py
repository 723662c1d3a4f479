"""Your own spacecraft: from physical inputs to an optimized design and its plots.

    python examples/own_spacecraft.py [--quick] [--out DIR]

A 300 kg hub with a 30 m beam slews 90 degrees in a 500 km orbit (the same spacecraft as
examples/scenarios/heavy_long.toml). The steps: build the Scenario from physical inputs,
carry the paper's starting gains over to it, recalibrate the weights of J, optimize the
10 areas and 4 gains under the box constraints (the paper's CU set), print the design in
physical units and plot the manoeuvre before and after. `--quick` shortens the manoeuvre
and stops after 2 iterations (a smoke run for the tests); the full run takes a few minutes
on one CPU core.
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
    parser.add_argument("--quick", action="store_true", help="short manoeuvre, 2 iterations (smoke run)")
    parser.add_argument("--out", default="own_spacecraft", help="folder for the plot (default: %(default)s)")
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
    )

    # 2. Starting gains. The paper's (1.5 N m/rad, 15 N m s/rad, 0.035 N/m, 0.35 N s/m)
    #    were chosen for its 732 kg m^2, 60 s slew and 20 m beam; starting_gains keeps what
    #    they do instead: the rigid closed loop's frequency x slew time and damping ratio,
    #    and the damping the tip force adds to the first bending mode.
    gains = cj.starting_gains(scenario)
    gamma0 = jnp.concatenate([jnp.ones(scenario.n_sections), gains])
    print("starting gains G1..G4:", [f"{g:.4g}" for g in gains])

    # 3. The weights. The paper's weights balance J's three terms on the paper's
    #    spacecraft only; here one term dominates. Recalibrate once at the starting design
    #    (each term = 111.73 / 3), then keep the weights for the whole optimization.
    print("with the paper's weights:", cj.cost_breakdown(gamma0, scenario), sep="\n")
    scenario = cj.calibrate_weights(scenario, gamma0)
    print("recalibrated:", cj.cost_breakdown(gamma0, scenario), sep="\n")

    # 4. Optimize under CU: 0.5 <= xi <= 1.5, mass free; gains free (in log variables).
    problem = cj.Problem(scenario, cj.ConstraintSet("CU"))
    record = cj.minimize(
        problem, cj.ProjectedGaussNewton(), cj.to_scaled(gamma0, scenario.n_sections),
        max_iter=2 if args.quick else 200, gtol=1e-3, verbose=True,
    )
    print(record)  # the design in physical units, J, the stop reason, the counts

    # 5. Before and after. Check the attitude at the end: as in the paper, the reference
    #    torque is the same for every design and J tracks the design's own rigid
    #    reference, so a design with less inertia than the uniform one is turned further
    #    than slew_angle and J does not charge it (the summary prints where it ends).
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
