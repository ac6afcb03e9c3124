"""What a plan and an error model can observe of the fixture, and joint estimation of what they can.

The station parameters `p` are the fixture's deviations and the table azimuth `A`. The stacked residuals
of the calibration (per bin of samples, whitened by the noise) depend on the sensor coefficients
`theta` and on `p` through the references. Their Jacobian at the nominal point, with the coefficients
at zero (they are small, ~1e-3), is

    J = [ -H | -G ]     H: mean regressor per bin and axis,   G = d(reference)/dp per bin and axis

* A station parameter whose column of `G` lies in the span of `H` is *absorbed*: a change of it is
  explained exactly by a change of the coefficients, `delta_theta = X delta_p` with
  `X = (H^T W H)^-1 H^T W G`, and the residuals do not move. A constant rotation `phi` of the body
  frame (every deviation of a single-mounting fixture is one) changes the references by `-phi x f`,
  which a full 9-term K absorbs as `delta_K = -[phi x]` (docs/calibration.md).
* What is not absorbed is observable; its Cramer-Rao sigma follows from `(J^T W J)^-1`.
* A parameter whose column of `G` is zero is seen by nothing: the table azimuth when the station's references
  leave out the earth rate (gravity is along the vertical the azimuth turns about). It is left out of the
  rank and null space (`unobservable_parameters`), and the joint estimate holds it at its prior.

The same binned residuals, with CasADi references, drive the joint (Gauss-Newton) estimation of the
coefficients, the deviations and the azimuth, with the station file's measurements as priors.
"""

from .analysis import IdentifiabilityReport, StationParameterFinding, analyse, unobservable_parameters
from .bins import Bins, bins_from_plan, bins_from_segments
from .functions import PlanFunctions, StationFunctions, as_plan_functions, rotation_vector, turn_axis
from .joint import JointProblem, JointResult, estimate_jointly, estimate_jointly_from_bins, prior_mask

__all__ = ["Bins", "IdentifiabilityReport", "JointProblem", "JointResult", "PlanFunctions", "StationFunctions",
           "StationParameterFinding", "analyse", "as_plan_functions", "bins_from_plan", "bins_from_segments",
           "estimate_jointly", "estimate_jointly_from_bins", "prior_mask", "rotation_vector", "turn_axis",
           "unobservable_parameters"]
