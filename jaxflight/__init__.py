"""jaxflight: differentiable, vmappable pitch–yaw–roll dynamics of spinning and finned
projectiles, with roll-orientation-dependent (Maple–Synge) aerodynamics.

Importing jaxflight never changes JAX's global configuration: enable float64 yourself
with `jax.config.update("jax_enable_x64", True)` (the CLI and the tests do).
"""

from ._aerodynamics import (
    COEFFICIENT_NAMES as COEFFICIENT_NAMES,
    AbstractCoefficient as AbstractCoefficient,
    Aerodynamics as Aerodynamics,
    MachTable as MachTable,
    convert_rate_derivatives as convert_rate_derivatives,
)
from ._atmosphere import (
    ISA1976 as ISA1976,
    AbstractAtmosphere as AbstractAtmosphere,
    ExponentialAtmosphere as ExponentialAtmosphere,
)
from ._case import Case as Case, load_case as load_case, parse_case as parse_case, table1 as table1
from ._flight import FlightCondition as FlightCondition
from ._initial import (
    AbstractInitialState as AbstractInitialState,
    DirectInitialState as DirectInitialState,
    ModalInitialState as ModalInitialState,
    roll_rate_from_twist as roll_rate_from_twist,
)
from ._models import (
    MODELS as MODELS,
    AbstractModel as AbstractModel,
    CoupledYawRoll as CoupledYawRoll,
    InducedRoll as InducedRoll,
    LinearTricyclic as LinearTricyclic,
    PrescribedRoll as PrescribedRoll,
    coupled_rhs as coupled_rhs,
    cubic_term as cubic_term,
    induced_roll_rhs as induced_roll_rhs,
    induced_roll_term as induced_roll_term,
    linear_rhs as linear_rhs,
    pack as pack,
    prescribed_roll_rhs as prescribed_roll_rhs,
    rate_from_xi_rate as rate_from_xi_rate,
    roll_acceleration as roll_acceleration,
    unpack as unpack,
    yaw_rates as yaw_rates,
)
from ._parameters import (
    Configuration as Configuration,
    NondimensionalParameters as NondimensionalParameters,
)
from ._results import RESULTS as RESULTS
from ._simulate import simulate as simulate
from ._solution import FlightSolution as FlightSolution
from ._vehicle import Vehicle as Vehicle

__version__ = "0.1.0"
