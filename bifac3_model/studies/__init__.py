"""Studies over many designs or parameter sets, each a batch evaluated in chunks by an engine
(:mod:`.engine`: this process, or a Dask cluster):

* :mod:`.tolerance` - Monte Carlo over manufacturing tolerances and the identified parameters'
  uncertainty: distributions of the force and t99 at working points;
* :mod:`.sensitivity` - global sensitivity (Sobol indices, Morris screening) with SALib;
* :mod:`.pareto` - multi-objective design optimisation (NSGA-II, pymoo);
* :mod:`.valves` - the smallest port conductance that meets a target t99, and the curve t99(C).
"""

from .engine import DaskEngine, EngineUnavailableError, LocalEngine, make_engine
from .tolerance import (
    GEOMETRY_TOLERANCES,
    PARAMETER_TOLERANCES,
    TOLERANCES,
    UNITS,
    Distribution,
    PointResult,
    ToleranceResult,
    WorkingPoint,
    check_covariance,
    check_study,
    check_tolerances,
    draw,
    tolerance_study,
)

__all__ = ["DaskEngine", "EngineUnavailableError", "LocalEngine", "make_engine", "GEOMETRY_TOLERANCES",
           "PARAMETER_TOLERANCES", "TOLERANCES", "UNITS", "Distribution", "PointResult", "ToleranceResult",
           "WorkingPoint", "check_covariance", "check_study", "check_tolerances", "draw", "tolerance_study"]
