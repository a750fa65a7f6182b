"""bifac3_model: the BiFAC3 actuator model of Ferraresi, Franco & Quaglia (2014), as a library.

Pure numerics (numpy, scipy), SI units inside; gauge pressures are named ``p_*``, absolute
ones ``P_*``. Equation numbers in docstrings refer to the paper.

>>> import bifac3_model as bm
>>> g, k = bm.PROTOTYPE.geometry, bm.PROTOTYPE.identified
>>> F = bm.identified_force(0.08, 0.0, 75e3, 75e3, g, k)   # tension mode at 75 kPa [N]
"""

from .constants import P_ATM, RHO_N, T_AMBIENT
from .errors import Bifac3Error, ComputeBudgetError, GeometryError, InvalidInputError, ModelDomainError, SolverError
from .identification.dataset import Dataset, TransientDataset, TransientRun
from .identification.static_loop import fit
from .identification.static_loop.diagnostics import residual_diagnostics
from .identification.static_loop.fit import fit_sequential
from .identification.static_loop.report import LoopReport
from .identification.static_loop.run import run_loop
from .identification.supply_times import ResponseTime, fit_supply_to_response_times
from .identification.testbench import Noise, synthetic_campaign, synthetic_transient, synthetic_transient_campaign
from .model.characteristics import (
    compression_a_characteristic,
    compression_b_characteristic,
    ideal_tension_characteristic,
    tension_characteristic,
)
from .model.effects import LIBRARY as EFFECTS
from .model.effects import Effect, augmented_force
from .model.forces import ideal_force, identified_force, simplified_force
from .model.geometry import TWO_OVER_PI, Geometry, SimplifiedGeometry, Stack, inverse_sinc, membrane_sag, phi_of_length
from .model.parameters import IdentifiedParameters
from .model.stiffness import pressure_gradient, regulated_stiffness
from .model.validity import ValidityWarning, check_validity
from .model.volumes import DeadVolumes, chamber_volume_derivatives, chamber_volumes, membrane_volume
from .modes import MODES, mode_pressures
from .presets import PRESETS, PROTOTYPE, TABLE_1
from .supply.flow import flow_function, port_mass_flow
from .supply.histories import Constant, Ramp, Sine, Step, Table
from .supply.load import Load, Simulation, simulate
from .supply.parameters import SupplyParameters, mode_supply_pressures, pressure_rates
from .supply.replay import Replay, replay
from .supply.response import StepResponse, closed_chamber_stiffness, natural_frequency, settling_time, step_response

__all__ = [
    "synthetic_campaign",
    "synthetic_transient",
    "synthetic_transient_campaign",
    "TransientDataset",
    "TransientRun",
    "Noise",
    "run_loop",
    "residual_diagnostics",
    "fit_sequential",
    "fit",
    "LoopReport",
    "augmented_force",
    "Effect",
    "EFFECTS",
    "Dataset",
    "Bifac3Error",
    "ComputeBudgetError",
    "Constant",
    "DeadVolumes",
    "Geometry",
    "GeometryError",
    "IdentifiedParameters",
    "InvalidInputError",
    "Load",
    "MODES",
    "mode_pressures",
    "ModelDomainError",
    "PRESETS",
    "PROTOTYPE",
    "P_ATM",
    "RHO_N",
    "Ramp",
    "Replay",
    "replay",
    "ResponseTime",
    "SimplifiedGeometry",
    "Simulation",
    "Sine",
    "SolverError",
    "Stack",
    "Step",
    "StepResponse",
    "SupplyParameters",
    "TABLE_1",
    "TWO_OVER_PI",
    "T_AMBIENT",
    "Table",
    "ValidityWarning",
    "chamber_volume_derivatives",
    "chamber_volumes",
    "check_validity",
    "closed_chamber_stiffness",
    "compression_a_characteristic",
    "compression_b_characteristic",
    "fit_supply_to_response_times",
    "flow_function",
    "ideal_force",
    "ideal_tension_characteristic",
    "identified_force",
    "inverse_sinc",
    "membrane_sag",
    "membrane_volume",
    "mode_supply_pressures",
    "natural_frequency",
    "phi_of_length",
    "port_mass_flow",
    "pressure_gradient",
    "pressure_rates",
    "regulated_stiffness",
    "settling_time",
    "simplified_force",
    "simulate",
    "step_response",
    "tension_characteristic",
]
