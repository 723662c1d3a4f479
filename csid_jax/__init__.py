"""csid_jax: differentiable control/structure integrated design of flexible spacecraft.

Importing csid_jax enables float64 in JAX (`jax_enable_x64`): the orbit radius (6.8e6 m)
and the beam's deflections (1e-3 m) cannot share float32.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._closed_loop import (
    ClosedLoop as ClosedLoop,
    StateLayout as StateLayout,
    reference_torque as reference_torque,
    reference_torque_amplitude as reference_torque_amplitude,
    rigid_inertia as rigid_inertia,
)
from ._constraints import ConstraintSet as ConstraintSet, project_design as project_design
from ._dynamics import FlexibleSpacecraft as FlexibleSpacecraft, relative_gravity as relative_gravity
from ._fea import BeamModel as BeamModel, assemble as assemble, beam_mass as beam_mass, beam_model as beam_model, beam_modes as beam_modes
from ._optimizers import (
    OPTIMIZERS as OPTIMIZERS,
    OptaxProjected as OptaxProjected,
    PaperDescent as PaperDescent,
    Problem as Problem,
    SpectralProjectedGradient as SpectralProjectedGradient,
    from_scaled as from_scaled,
    minimize as minimize,
    to_scaled as to_scaled,
)
from ._performance import (
    CostBreakdown as CostBreakdown,
    calibrate_weights as calibrate_weights,
    cost_breakdown as cost_breakdown,
    performance_index as performance_index,
)
from ._scenario import Scenario as Scenario, initial_design as initial_design
from ._simulate import (
    Trajectory as Trajectory,
    closed_loop as closed_loop,
    initial_state as initial_state,
    simulate as simulate,
    state_scales as state_scales,
)

__version__ = "0.1.0"
