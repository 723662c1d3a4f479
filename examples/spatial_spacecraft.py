"""A 3-D spacecraft of your own: a 3-axis slew about a non-principal axis, J and its
gradient, two optimizer iterations, the manoeuvre simulated and plotted.

    python examples/spatial_spacecraft.py [--quick] [--out DIR]

A 300 kg hub of unequal principal inertias (150, 220, 260 kg m^2 about a1, a2, a3) carries
a 15 m beam in a 500 km orbit and slews 30 degrees about the hub axis (0.4, 0.4, 1),
rest to rest in 60 s, from a rolled and pitched start; J integrates to 120 s
(docs/own-spacecraft-3d.md walks through it). `--quick` slews in 10 s with J to 15 s,
keeps one mode per bending family on a 3-section beam and stops after one iteration (a
smoke run for the tests). Every step prints its wall time: most of the first calls is
compiling.
"""

import argparse
import math
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")  # files only; no display needed
from plot_spatial import plot_spatial_trajectory  # examples/plot_spatial.py, beside this file

import csid_jax as cj


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python examples/spatial_spacecraft.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="10 s slew, J to 15 s, 1 + 1 modes, 3 sections, 1 iteration",
    )
    parser.add_argument(
        "--out", default="spatial_spacecraft", help="folder for the plot (default: %(default)s)"
    )
    args = parser.parse_args(argv)
    cj.configure_cpu()  # before any JAX computation
    started = time.perf_counter()

    def timed(what, since):
        now = time.perf_counter()
        print(f"[time] {what}: {now - since:.1f} s")
        return now

    # 1. The spacecraft (SI units, radians). Hub axes: a1 along the beam, a3 the orbit
    #    normal at yaw = roll = pitch = 0, a2 completing them. The start: 3-2-1 Euler
    #    angles relative to the orbital frame (yaw theta0, then pitch0, then roll0).
    #    The slew: slew_angle about the body-fixed axis slew_axis (normalised), which is
    #    no principal axis here, so the reference torque also holds off the gyroscopic
    #    torque; reference="design" fits it to each design's own rigid inertia.
    size = dict(n_modes=1, n_modes_out=1, n_sections=3) if args.quick else {}
    slew_time, t_final = (10.0, 15.0) if args.quick else (60.0, 120.0)
    scenario = cj.SpatialScenario.at_altitude(
        500e3,  # m above cj.EARTH_RADIUS
        hub_mass=300.0,  # kg
        hub_inertia_1=150.0,  # kg m^2 about a1 (along the beam)
        hub_inertia_2=220.0,  # kg m^2 about a2
        hub_inertia=260.0,  # kg m^2 about a3 (J3; each J at most the sum of the other two)
        beam_length=15.0,  # m; areas and material nominal
        theta0=math.radians(40.0),  # yaw from the local vertical, about the orbit normal
        pitch0=math.radians(-5.0),
        roll0=math.radians(10.0),
        slew_axis=(0.4, 0.4, 1.0),  # hub axes, normalised by the scenario
        slew_angle=math.radians(-30.0),
        slew_time=slew_time,  # s, the bang-bang reference torque's duration
        t_final=t_final,  # s, the end of J's integral
        reference="design",
        **size,
    )

    # 2. The start, as for a planar spacecraft: uniform areas, the paper's gains carried
    #    over (they act alike on every axis and both tip deflections), the weights of J
    #    calibrated there (one simulation, compiled first).
    scenario, gamma0 = cj.starting_point(scenario)
    layout = scenario.design
    print(
        "hub inertias (J1, J2, J3):",
        scenario.hub_inertias.tolist(),
        "kg m^2; slew axis:",
        scenario.slew_unit_axis.tolist(),
    )
    print(layout.describe(gamma0))
    print(cj.cost_breakdown(gamma0, scenario))
    clock = timed("scenario and starting point (weights calibrated, compile included)", started)

    # 3. J and its gradient in the optimizer's variables z = [xi, log G] (the problem's
    #    compiled function, which the optimizer then reuses): first call compiles.
    problem = cj.Problem(scenario, cj.ConstraintSet("CU"))
    z0 = layout.to_scaled(gamma0)
    J, grad = problem.value_and_grad(z0)
    clock = timed("J and gradient, first call (compile included)", clock)
    J, grad = problem.value_and_grad(z0)
    clock = timed("J and gradient, compiled", clock)
    # z holds xi, then log G: the gains' entries are dJ/dlog G = G dJ/dG.
    print(
        f"J = {J:.6g}; dJ/dz:",
        ", ".join(f"{n} {g:+.4g}" for n, g in zip(layout.names, grad, strict=True)),
    )

    # 4. A couple of iterations. BFGS needs only J and its gradient, already compiled
    #    (Gauss-Newton's forward sensitivities would compile another solve).
    record = cj.minimize(
        problem, cj.ProjectedBFGS(), z0, max_iter=1 if args.quick else 2, verbose=True
    )
    print(record)
    clock = timed(f"{record.iterations} optimizer iteration(s)", clock)

    # 5. The manoeuvre before and after (`print(record)` said where the reference ends, on
    #    the slew axis and off it). Jitted: the second design reuses the first's compile.
    simulate = eqx.filter_jit(cj.simulate)
    before, after = simulate(gamma0, scenario), simulate(jnp.asarray(record.gamma), scenario)
    print("after:", after, sep="\n")
    fig, _ = plot_spatial_trajectory(
        after, reference=before, label="after", reference_label="start"
    )
    fig.suptitle("30 degree slew about (0.4, 0.4, 1): 300 kg hub, 15 m beam")
    fig.tight_layout()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "spatial_manoeuvre.png", dpi=120)
    print(f"wrote {out / 'spatial_manoeuvre.png'}")
    timed("simulate and plot (compile included)", clock)
    timed("total", started)


if __name__ == "__main__":
    main()
