"""The public names of jaxflight, imported eagerly.

`jaxflight/__init__.py` re-exports everything here lazily (on first attribute access), so
that `jaxflight --help` and `--version` do not import JAX. Add new public names here.
"""

from ._aerodynamics import (
    COEFFICIENT_NAMES as COEFFICIENT_NAMES,
    COEFFICIENTS as COEFFICIENTS,
    RATE_DERIVATIVES as RATE_DERIVATIVES,
    AbstractCoefficient as AbstractCoefficient,
    Aerodynamics as Aerodynamics,
    CoefficientInfo as CoefficientInfo,
    MachAoaTable as MachAoaTable,
    MachTable as MachTable,
    convert_rate_derivatives as convert_rate_derivatives,
)
from ._analysis.ballistic_match import (
    BallisticMatch as BallisticMatch,
    ballistic_match as ballistic_match,
)
from ._analysis.circular import (
    CircularMotion as CircularMotion,
    circular_motions as circular_motions,
    integrated_stability as integrated_stability,
    murphy_circular_approximation as murphy_circular_approximation,
    perturbation_matrix as perturbation_matrix,
)
from ._analysis.combined import (
    combined_initial_modes as combined_initial_modes,
    combined_nonresonant as combined_nonresonant,
)
from ._analysis.critical import (
    CriticalRollRates as CriticalRollRates,
    cl0_for_roll_rate as cl0_for_roll_rate,
    cl0_star_for_roll_rate as cl0_star_for_roll_rate,
    critical_roll_rates as critical_roll_rates,
    design_roll_rate as design_roll_rate,
    frequency_ratio as frequency_ratio,
    magnus_critical_pbar as magnus_critical_pbar,
    magnus_critical_roll_rate as magnus_critical_roll_rate,
    ratio_pbar as ratio_pbar,
    resonance_pbar as resonance_pbar,
    resonance_roll_rate as resonance_roll_rate,
    singular_pbar as singular_pbar,
    singular_roll_rates as singular_roll_rates,
    steady_pbar as steady_pbar,
    steady_roll_rate as steady_roll_rate,
)
from ._analysis.induced_roll_ms import (
    induced_roll_rate as induced_roll_rate,
    induced_roll_slow_flow as induced_roll_slow_flow,
)
from ._analysis.linear_theory import (
    LinearTheory as LinearTheory,
    TricyclicMotion as TricyclicMotion,
    exact_exponents as exact_exponents,
    exact_restoring as exact_restoring,
    linear_theory as linear_theory,
    murphy_coefficients as murphy_coefficients,
    repose_drift as repose_drift,
    tricyclic_solution as tricyclic_solution,
    trim_response as trim_response,
    vacuum_drift as vacuum_drift,
    yaw_of_repose as yaw_of_repose,
    yaw_of_repose_approx as yaw_of_repose_approx,
)
from ._analysis.maple_synge import (
    MAPLE_SYNGE_NAMES as MAPLE_SYNGE_NAMES,
    fixed_plane_coefficients as fixed_plane_coefficients,
    fixed_plane_from_coefficients as fixed_plane_from_coefficients,
    fixed_plane_moments as fixed_plane_moments,
    maple_synge_moment as maple_synge_moment,
)
from ._analysis.multiple_scales import (
    cubic_response as cubic_response,
    modal_frequencies as modal_frequencies,
    resonant_gain as resonant_gain,
    resonant_spin as resonant_spin,
)
from ._analysis.nonresonant import (
    nonresonant_initial_modes as nonresonant_initial_modes,
    nonresonant_yaw as nonresonant_yaw,
)
from ._analysis.reentry_ms import (
    ReentryMultipleScalesSolution as ReentryMultipleScalesSolution,
    ReentryScales as ReentryScales,
    reentry_critical_roll_rate as reentry_critical_roll_rate,
    reentry_multiple_scales as reentry_multiple_scales,
    reentry_scales as reentry_scales,
)
from ._analysis.resonance_map import (
    ResonanceMap as ResonanceMap,
    plot_resonance_map as plot_resonance_map,
    resonance_map as resonance_map,
)
from ._analysis.resonance_passage import (
    lock_in_amplitude as lock_in_amplitude,
    lock_in_phase as lock_in_phase,
    resonance_passage as resonance_passage,
    resonance_passage_flow as resonance_passage_flow,
    roll_drive_at_resonance as roll_drive_at_resonance,
)
from ._analysis.resonance_stability import (
    ResonanceCoefficients as ResonanceCoefficients,
    resonance_coefficients as resonance_coefficients,
    resonance_eigenvalues as resonance_eigenvalues,
    resonance_root_locus as resonance_root_locus,
    resonance_slow_flow as resonance_slow_flow,
    resonance_stability_matrix as resonance_stability_matrix,
    resonance_stability_matrix_as_printed as resonance_stability_matrix_as_printed,
)
from ._analysis.resonant import (
    nutation_slow_flow as nutation_slow_flow,
    resonant_initial_modes as resonant_initial_modes,
    resonant_phase_flow as resonant_phase_flow,
    resonant_saddle as resonant_saddle,
    resonant_separatrix as resonant_separatrix,
    resonant_yaw as resonant_yaw,
)
from ._analysis.side_moment import (
    SideMomentCircularMotion as SideMomentCircularMotion,
    SideMomentCoefficients as SideMomentCoefficients,
    side_moment_amplitude_rate as side_moment_amplitude_rate,
    side_moment_characteristic as side_moment_characteristic,
    side_moment_circular_motions as side_moment_circular_motions,
    side_moment_integrate as side_moment_integrate,
    side_moment_jacobian as side_moment_jacobian,
    side_moment_rhs as side_moment_rhs,
)
from ._analysis.yaw_of_repose import (
    ReposeHistory as ReposeHistory,
    drift_estimate as drift_estimate,
    repose_along_trajectory as repose_along_trajectory,
)
from ._atmosphere import (
    ISA1976 as ISA1976,
    AbstractAtmosphere as AbstractAtmosphere,
    ExponentialAtmosphere as ExponentialAtmosphere,
    ISA1976Deviations as ISA1976Deviations,
)
from ._case import (
    Case as Case,
    CaseError as CaseError,
    RunSettings as RunSettings,
    load_case as load_case,
    parse_case as parse_case,
    table1 as table1,
    table1_text as table1_text,
)
from ._ensemble.contract_engine import (
    ModelChunkOutputs as ModelChunkOutputs,
    run_model_chunk as run_model_chunk,
)
from ._ensemble.dispersion import (
    AbstractDistribution as AbstractDistribution,
    Dispersion as Dispersion,
    DispersionError as DispersionError,
    Fixed as Fixed,
    LogNormal as LogNormal,
    Normal as Normal,
    TruncatedNormal as TruncatedNormal,
    Uniform as Uniform,
)
from ._ensemble.driver import EnsembleJob as EnsembleJob, run_ensemble as run_ensemble
from ._ensemble.engine import (
    ChunkOutputs as ChunkOutputs,
    EnsembleSettings as EnsembleSettings,
    refine_chunk as refine_chunk,
    run_chunk as run_chunk,
)
from ._ensemble.executors import (
    ChunkError as ChunkError,
    DaskExecutor as DaskExecutor,
    LocalExecutor as LocalExecutor,
    ShardedExecutor as ShardedExecutor,
)
from ._ensemble.stats import (
    Probability as Probability,
    binned_outcome as binned_outcome,
    clopper_pearson_interval as clopper_pearson_interval,
    format_summary as format_summary,
    plot_histogram as plot_histogram,
    plot_outcome_map as plot_outcome_map,
    probability as probability,
    quantiles as quantiles,
    statistic_function as statistic_function,
    statistic_gradient as statistic_gradient,
    summarize as summarize,
    wilson_interval as wilson_interval,
)
from ._ensemble.trajectory_stats import (
    format_trajectory_summary as format_trajectory_summary,
    nominal_sensitivities as nominal_sensitivities,
    trajectory_summary as trajectory_summary,
)
from ._fit import (
    CHANNELS as CHANNELS,
    FREE_NAMES as FREE_NAMES,
    FitResult as FitResult,
    FlightData as FlightData,
    ObservationError as ObservationError,
    RangeData as RangeData,
    fit as fit,
    from_arrays as from_arrays,
    random_initial_states as random_initial_states,
    read_observations as read_observations,
    station_times as station_times,
    synthesize as synthesize,
    write_observations as write_observations,
)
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
    AbstractYawRollModel as AbstractYawRollModel,
    CoupledYawRoll as CoupledYawRoll,
    InducedRoll as InducedRoll,
    LaunchState as LaunchState,
    LinearTricyclic as LinearTricyclic,
    PointMass as PointMass,
    PointMassConfiguration as PointMassConfiguration,
    PointMassParameters as PointMassParameters,
    PrescribedRoll as PrescribedRoll,
    RawSolution as RawSolution,
    TrajectorySolution as TrajectorySolution,
    coupled_rhs as coupled_rhs,
    cubic_term as cubic_term,
    induced_roll_rhs as induced_roll_rhs,
    induced_roll_term as induced_roll_term,
    linear_rhs as linear_rhs,
    pack as pack,
    point_mass_rhs as point_mass_rhs,
    prescribed_roll_rhs as prescribed_roll_rhs,
    rate_from_xi_rate as rate_from_xi_rate,
    roll_acceleration as roll_acceleration,
    unpack as unpack,
    yaw_rates as yaw_rates,
)
from ._models._trajectory_env import (
    Coriolis as Coriolis,
    TrajectoryEnvironment as TrajectoryEnvironment,
    WindProfile as WindProfile,
)
from ._models.modified_point_mass import (
    ModifiedPointMass as ModifiedPointMass,
    ModifiedPointMassParameters as ModifiedPointMassParameters,
    ModifiedPointMassSolution as ModifiedPointMassSolution,
    modified_point_mass_rhs as modified_point_mass_rhs,
)
from ._models.murphy_cubic import (
    MurphyCoefficients as MurphyCoefficients,
    MurphyCubic as MurphyCubic,
    MurphyInitialState as MurphyInitialState,
    MurphySolution as MurphySolution,
    murphy_cubic_rhs as murphy_cubic_rhs,
)
from ._models.polar import (
    PolarExact as PolarExact,
    geometric_factor as geometric_factor,
    polar_form as polar_form,
    polar_rhs as polar_rhs,
    polar_xi_rate as polar_xi_rate,
)
from ._models.reentry import (
    EntryCondition as EntryCondition,
    Reentry as Reentry,
    ReentryAerodynamics as ReentryAerodynamics,
    ReentryConfiguration as ReentryConfiguration,
    ReentryInitialState as ReentryInitialState,
    ReentryParameters as ReentryParameters,
    ReentrySolution as ReentrySolution,
    reentry_rhs as reentry_rhs,
)
from ._models.six_dof import (
    SixDof as SixDof,
    SixDofAerodynamics as SixDofAerodynamics,
    SixDofConfiguration as SixDofConfiguration,
    SixDofLaunch as SixDofLaunch,
    SixDofSolution as SixDofSolution,
    six_dof_rhs as six_dof_rhs,
)
from ._optimize import OptimizeResult as OptimizeResult, optimize as optimize
from ._parameters import (
    Configuration as Configuration,
    NondimensionalParameters as NondimensionalParameters,
)
from ._plausibility import PlausibilityWarning as PlausibilityWarning
from ._results import RESULTS as RESULTS
from ._simulate import simulate as simulate
from ._solution import FlightSolution as FlightSolution
from ._trajectory import (
    AimSolution as AimSolution,
    FiringTable as FiringTable,
    aim as aim,
    firing_table as firing_table,
    plot_trajectory as plot_trajectory,
    trajectory_figure as trajectory_figure,
    trajectory_table as trajectory_table,
    write_trajectory as write_trajectory,
)
from ._vehicle import Vehicle as Vehicle
from .cases import CaseInfo as CaseInfo, list_cases as list_cases
