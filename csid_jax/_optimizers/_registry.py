"""[`csid_jax.OPTIMIZERS`][]: the built-in optimizers by name."""

from ._bfgs import ProjectedBFGS
from ._gauss_newton import ProjectedGaussNewton
from ._newton import ProjectedNewton
from ._optax_projected import OptaxProjected
from ._paper_descent import PaperDescent
from ._spg import SpectralProjectedGradient

OPTIMIZERS = {
    "gauss-newton": ProjectedGaussNewton,
    "newton": ProjectedNewton,
    "bfgs": ProjectedBFGS,
    "spg": SpectralProjectedGradient,
    "paper": PaperDescent,
    "adam": OptaxProjected,
}
"""Each optimizer's class by name (the sweep's `--optimizer`)."""
