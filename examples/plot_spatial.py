"""Plot a 3-D manoeuvre: what `cj.simulate(gamma, spatial_scenario)` returns.

    from plot_spatial import plot_spatial_trajectory   # run from examples/, or put it on sys.path
    fig, axes = plot_spatial_trajectory(cj.simulate(gamma, scenario))

The library does not depend on matplotlib; this helper does.
"""

from __future__ import annotations

import numpy as np

_AXES = ("a1", "a2", "a3")


def plot_spatial_trajectory(
    trajectory, reference=None, ax=None, *, label="design", reference_label="reference"
):
    """Draw a `csid_jax.SpatialTrajectory` in three panels against time (s):

    1. roll, pitch and yaw relative to the orbital frame (3-2-1), deg, with its rigid
       reference's (`attitude_ref`) thin and dotted;
    2. the attitude error phi, the rotation vector from the rigid reference to the hub
       (hub axes a1, a2, a3), deg, and its norm |phi|;
    3. the tip deflections v(L) in the orbit plane and w(L) out of it, m.

    **Arguments:** `trajectory`, a `SpatialTrajectory` (any object with its `t`,
    `attitude`, `attitude_ref`, `attitude_error` and `tip_deflection`); `reference`,
    another one drawn dashed for comparison (e.g. the starting design's; None: none);
    `ax`, three matplotlib Axes to draw into (None: a new figure); `label` and
    `reference_label` name the two in the legends.

    **Returns:** `(fig, axes)`.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(3, 1, figsize=(7, 8.5), sharex=True)
    ax = list(ax)
    if len(ax) != 3:
        raise ValueError(
            f"plot_spatial_trajectory: ax must be three Axes (attitude, error, tip), got {len(ax)}."
        )
    drawn = [(trajectory, label, "-")] + (
        [] if reference is None else [(reference, reference_label, "--")]
    )
    for tr, name, style in drawn:
        t = np.asarray(tr.t)
        attitude, error = (
            np.degrees(np.asarray(tr.attitude)),
            np.degrees(np.asarray(tr.attitude_error)),
        )
        tip = np.asarray(tr.tip_deflection)
        for i, angle in enumerate(("roll", "pitch", "yaw")):
            ax[0].plot(t, attitude[:, i], style, color=f"C{i}", label=f"{angle}, {name}")
        for i, axis in enumerate(_AXES):
            ax[1].plot(t, error[:, i], style, color=f"C{i}", label=f"phi about {axis}, {name}")
        ax[1].plot(
            t, np.linalg.norm(error, axis=1), style, color="k", lw=0.9, label=f"|phi|, {name}"
        )
        ax[2].plot(t, tip[:, 0], style, color="C0", label=f"v(L), in orbit plane, {name}")
        ax[2].plot(t, tip[:, 1], style, color="C1", label=f"w(L), out of plane, {name}")
    # One rigid reference: the trajectory's own (the commanded slew of its design).
    reference_attitude = np.degrees(np.asarray(trajectory.attitude_ref))
    for i in range(3):
        ax[0].plot(
            trajectory.t,
            reference_attitude[:, i],
            ":",
            color="k",
            lw=0.8,
            label="rigid reference" if i == 0 else None,
        )
    ax[0].set_ylabel("roll, pitch, yaw (deg)")
    ax[1].set_ylabel("attitude error phi (deg)")
    ax[2].set_ylabel("tip deflection (m)")
    ax[2].set_xlabel("time (s)")
    for a in ax:
        a.legend(fontsize=7, ncol=2)
        a.grid(alpha=0.3)
    return ax[0].figure, ax
