"""Studies beyond the paper, each `python -m experiments.studies NAME`:

- `orbit`: when do orbital dynamics change the optimal design? Cases 1 and 10 optimized
  with and without the orbit over slew times t_m = 60 .. 1200 s.
- `pareto`: the mass-performance front of CU and UU over mass weights a = 0.01 .. 100
  per kg, warm-started along a.
- `sensitivity`: d gamma* / dp of the case 1 and case 10 optima by the implicit function
  theorem, checked against re-optimizing at p (1 +- 1 %).
- `paper-check`: the paper's published designs evaluated in this model, and the weights
  fitted to its published J values.
- `slew3d`: case 1 in the 3-D model for an in-plane, an out-of-plane and a 3-axis
  eigenaxis slew, and what the planar optimum costs on each.
- `robust`: cases 1 and 10 optimized for the nominal spacecraft, the mean of J over
  sampled spacecraft (material, hub, orbit, slew time) and mean + 2 std, flown on 1,000
  fresh samples: the price of robustness against the tail it avoids.
- `appendages`: a hub with two mirrored wings and a boom co-designed for a 3-axis slew,
  how the optimum shares the beam mass between them, against one beam of the same mass.
- `actuators`: case 1 under a sweep of hub-torque limits down past the reference
  torque, the tip actuator and sensor placed along the beam, and re-optimized with a
  damping floor on every mode; the margins before and after.

Each writes `<out>/<name>/`: `<name>.json`, its figures (`*.png`) and `<name>.md`, a
markdown section for the README. The optimizations run as Dask tasks (the sweep's own,
`experiments.engine.tasks` and `experiments.engine.cluster`) on an embedded cluster or on `--scheduler`;
each study's `PLANS` holds its full and its `--quick` version.
"""

STUDIES = (
    "orbit",
    "pareto",
    "sensitivity",
    "paper-check",
    "slew3d",
    "robust",
    "appendages",
    "actuators",
)
