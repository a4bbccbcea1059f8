"""Coefficient identification from range or flight data.

Public names are re-exported from `jaxflight/__init__.py`; the CLI subcommands live in
`fit_cli` and `synth_cli` (`add_parser(subparsers)`, `run(args) -> int`).
"""

from .data import (
    CHANNELS as CHANNELS,
    FlightData as FlightData,
    ObservationError as ObservationError,
    RangeData as RangeData,
    from_arrays as from_arrays,
    read_csv as read_csv,
    read_netcdf as read_netcdf,
    read_observations as read_observations,
    write_csv as write_csv,
    write_netcdf as write_netcdf,
    write_observations as write_observations,
)
from .fitter import fit as fit
from .problem import FREE_NAMES as FREE_NAMES
from .report import FitResult as FitResult
from .synth import (
    DEFAULT_NOISE as DEFAULT_NOISE,
    random_initial_states as random_initial_states,
    station_times as station_times,
    synthesize as synthesize,
)
