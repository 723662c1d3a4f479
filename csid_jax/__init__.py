"""csid_jax: differentiable control/structure integrated design of flexible spacecraft.

WARNING: importing csid_jax turns on float64 in JAX (`jax_enable_x64 = True`) for the
whole process, your own JAX code included: arrays made without a dtype become float64.
The orbit radius (6.8e6 m) and the beam's deflections (1e-3 m) cannot share float32.

A rigid hub with a flexible beam, in a circular orbit, slews through a commanded angle
under feedback control. The design gamma holds the area ratios xi of the beam's
`n_sections` sections, then the feedback gains G1..G4 (`Scenario.design` names its
layout); csid_jax simulates the manoeuvre (Kane's equations of hub,
beam and orbit, solved by diffrax) and makes the performance index J(gamma), which
charges the beam's vibration, the control effort, the tracking error and optionally the
beam's mass, a pure JAX function: jax.grad, jit, vmap, jax.hessian and the jvp of its
gradient apply to it; jax.jvp and jax.jacfwd of J itself need
performance_index(..., adjoint=diffrax.ForwardMode()) (the default adjoint is reverse mode).

Where to start:

    import csid_jax as cj
    cj.configure_cpu()                        # first thing in a script: faster on a CPU
    scenario = cj.Scenario()                  # the paper's spacecraft; every field in SI units
    gamma = cj.initial_design("uniform")      # (n_design,): xi_1..xi_n, then G1..G4
    J = cj.performance_index(gamma, scenario) # 111.73; jax.grad of it is the adjoint gradient
    trajectory = cj.simulate(gamma, scenario) # the manoeuvre: attitude, tip deflection, torque
    problem = cj.Problem(scenario, cj.ConstraintSet("CU"))  # or "UC", "CC", "UU"
    record = cj.minimize(problem, cj.ProjectedGaussNewton(), scenario.design.to_scaled(gamma))

- Scenario: every parameter, initial condition, weight and solver setting (help(cj.Scenario)).
- performance_index, cost_breakdown, sensitivities: J, its terms, its derivatives.
- Problem, ConstraintSet, minimize: the constrained optimization and its record.
- starting_point(scenario): your own spacecraft's start (starting gains, calibrated
  weights); use Scenario(reference="design") so every design performs the slew, and
  slew_check(gamma, scenario) to see whether a design does.
- simulate: the trajectory of a design; linearize: its closed loop's modes (damping
  ratios, frequencies) about a state of the manoeuvre.
- Uncertainty, RobustObjective: robust design over sampled spacecraft (the mean of J,
  mean + k std, CVaR, a chance constraint), the samples under jax.vmap.
- SpatialScenario: the paper's general 3-D system (quaternion attitude, bending in and out
  of the orbit plane, 3-axis slews); performance_index, its gradient and the optimizers
  take it like a Scenario.
- AppendageScenario, Appendage: a 3-D hub carrying several flexible appendages, each
  clamped at its own point and pointing its own way.

The study of the paper: `python -m experiments.sweep` from a checkout. Documentation:
README.md and the docs site (`mkdocs serve`).
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._appendages._appendage import Appendage as Appendage
from ._appendages._closed_loop import appendage_spacecraft as appendage_spacecraft
from ._appendages._dynamics import AppendageSpacecraft as AppendageSpacecraft
from ._appendages._scenario import AppendageScenario as AppendageScenario
from ._appendages._trajectory import AppendageTrajectory as AppendageTrajectory
from ._model import AbstractClosedLoop as AbstractClosedLoop
from ._model import AbstractStateLayout as AbstractStateLayout
from ._model import Model as Model
from ._model import StateGroup as StateGroup
from ._model import closed_loop as closed_loop
from ._model import initial_state as initial_state
from ._model import model_of as model_of
from ._model import register_model as register_model
from ._model import slew_check as slew_check
from ._model import state_scales as state_scales
from ._optimizers._bfgs import ProjectedBFGS as ProjectedBFGS
from ._optimizers._gauss_newton import ProjectedGaussNewton as ProjectedGaussNewton
from ._optimizers._minimize import minimize as minimize
from ._optimizers._newton import ProjectedNewton as ProjectedNewton
from ._optimizers._optax_projected import OptaxProjected as OptaxProjected
from ._optimizers._optimizer import AbstractOptimizer as AbstractOptimizer
from ._optimizers._optimizer import StopReason as StopReason
from ._optimizers._paper_descent import PaperDescent as PaperDescent
from ._optimizers._record import OptimizationRecord as OptimizationRecord
from ._optimizers._registry import OPTIMIZERS as OPTIMIZERS
from ._optimizers._spg import SpectralProjectedGradient as SpectralProjectedGradient
from ._optimizers._stop import MassRayStop as MassRayStop
from ._performance._gains import starting_gains as starting_gains
from ._performance._margin_floor import MarginFloor as MarginFloor
from ._performance._objective import PerformanceObjective as PerformanceObjective
from ._performance._performance import CostBreakdown as CostBreakdown
from ._performance._performance import calibrate_weights as calibrate_weights
from ._performance._performance import cost_breakdown as cost_breakdown
from ._performance._performance import performance_index as performance_index
from ._performance._sensitivity import Sensitivities as Sensitivities
from ._performance._sensitivity import sensitivities as sensitivities
from ._performance._starting_point import starting_point as starting_point
from ._planar._closed_loop import ClosedLoop as ClosedLoop
from ._planar._closed_loop import StateLayout as StateLayout
from ._planar._closed_loop import reference_torque_amplitude as reference_torque_amplitude
from ._planar._closed_loop import rigid_inertia as rigid_inertia
from ._planar._dynamics import FlexibleSpacecraft as FlexibleSpacecraft
from ._planar._integrals import IntegralLayout as IntegralLayout
from ._planar._integrals import ModalIntegrals as ModalIntegrals
from ._planar._integrals import modal_integrals as modal_integrals
from ._planar._trajectory import Trajectory as Trajectory
from ._problem._constraints import BlockConstraint as BlockConstraint
from ._problem._constraints import ConstraintSet as ConstraintSet
from ._problem._constraints import mass_targets as mass_targets
from ._problem._objective import AbstractObjective as AbstractObjective
from ._problem._problem import Problem as Problem
from ._problem._problem import from_scaled as from_scaled
from ._problem._problem import to_scaled as to_scaled
from ._robust._robust import ChanceConstraint as ChanceConstraint
from ._robust._robust import CVaR as CVaR
from ._robust._robust import Mean as Mean
from ._robust._robust import MeanStd as MeanStd
from ._robust._robust import RobustObjective as RobustObjective
from ._robust._robust import robust_index as robust_index
from ._robust._robust import sampled_costs as sampled_costs
from ._robust._robust import sampled_peaks as sampled_peaks
from ._robust._uncertainty import ScenarioSamples as ScenarioSamples
from ._robust._uncertainty import Uncertain as Uncertain
from ._robust._uncertainty import Uncertainty as Uncertainty
from ._robust._uncertainty import load_uncertainty as load_uncertainty
from ._robust._uncertainty import paper_uncertainty as paper_uncertainty
from ._robust._uncertainty import uncertainty_from_mapping as uncertainty_from_mapping
from ._runtime import XLA_CPU_FLAGS as XLA_CPU_FLAGS
from ._runtime import configure_cpu as configure_cpu
from ._saturation import ActuatorLimits as ActuatorLimits
from ._saturation import saturate as saturate
from ._scenario._design import DesignLayout as DesignLayout
from ._scenario._design_file import SavedDesign as SavedDesign
from ._scenario._design_file import load_design as load_design
from ._scenario._design_file import save_design as save_design
from ._scenario._scenario import EARTH_RADIUS as EARTH_RADIUS
from ._scenario._scenario import FIELD_UNITS as FIELD_UNITS
from ._scenario._scenario import SOLVERS as SOLVERS
from ._scenario._scenario import Scenario as Scenario
from ._scenario._scenario import initial_design as initial_design
from ._scenario._scenario import scenario_fields as scenario_fields
from ._scenario._scenario_file import load_scenario as load_scenario
from ._scenario._scenario_file import scenario_file_defaults as scenario_file_defaults
from ._scenario._scenario_file import scenario_from_mapping as scenario_from_mapping
from ._scenario._scenario_file import scenario_to_mapping as scenario_to_mapping
from ._shared import PointKinematics as PointKinematics
from ._shared import reference_torque as reference_torque
from ._shared import relative_gravity as relative_gravity
from ._solve._discrete_adjoint import DiscreteAdjoint as DiscreteAdjoint
from ._solve._discrete_adjoint import solve_final_state as solve_final_state
from ._solve._linearize import Linearization as Linearization
from ._solve._linearize import Margins as Margins
from ._solve._linearize import linearize as linearize
from ._solve._linearize import loop_margins as loop_margins
from ._solve._simulate import checkpoint_adjoint as checkpoint_adjoint
from ._solve._simulate import simulate as simulate
from ._solve._slew import SLEW_MISS_TOLERANCE as SLEW_MISS_TOLERANCE
from ._solve._slew import SlewCheck as SlewCheck
from ._spatial._closed_loop import SpatialClosedLoop as SpatialClosedLoop
from ._spatial._closed_loop import SpatialStateLayout as SpatialStateLayout
from ._spatial._closed_loop import spatial_spacecraft as spatial_spacecraft
from ._spatial._dynamics import SpatialBeam as SpatialBeam
from ._spatial._dynamics import SpatialSpacecraft as SpatialSpacecraft
from ._spatial._integrals import SpatialIntegrals as SpatialIntegrals
from ._spatial._scenario import SpatialScenario as SpatialScenario
from ._spatial._slew import spatial_slew_check as spatial_slew_check
from ._spatial._trajectory import SpatialTrajectory as SpatialTrajectory
from ._structure._fea import BeamModel as BeamModel
from ._structure._fea import BeamPoint as BeamPoint
from ._structure._fea import assemble as assemble
from ._structure._fea import beam_mass as beam_mass
from ._structure._fea import beam_model as beam_model
from ._structure._fea import beam_modes as beam_modes
from ._structure._fea import beam_point as beam_point
from ._structure._frame import FrameBeam as FrameBeam
from ._structure._frame import FrameModes as FrameModes
from ._structure._frame import frame_matrices as frame_matrices
from ._structure._frame import frame_modes as frame_modes

__version__ = "0.2.0"

# Each model registers itself with the protocol (csid_jax._model) when imported.
from . import _planar, _spatial, _appendages  # noqa: E402, F401, I001 (each registers its model)
