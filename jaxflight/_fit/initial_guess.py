"""Starting values of the per-flight nuisance (initial-state) values, and noise levels.

The model says how to guess its nuisance values from the observations
(`AbstractModel.guess_nuisance`; for the yaw–roll models a local polynomial fit of the
early motion, as in range data reduction).
"""

import numpy as np

from .._case import Case
from .._models import AbstractModel
from .data import FlightData


def noise_scale(y) -> float:
    """Robust noise estimate from fourth differences: `1.4826 MAD(Δ⁴y)/√70`.

    For smooth motion sampled densely the fourth difference is dominated by the noise
    (whose fourth difference has variance 70 σ²); used only to weight channels before
    the first residuals exist.
    """
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    if y.size < 8:
        return float("nan")
    d4 = np.diff(y, 4)
    return float(1.4826 * np.median(np.abs(d4 - np.median(d4))) / np.sqrt(70.0))


def guess_initial_state(
    model: AbstractModel, flight: FlightData, case: Case, config=None
) -> np.ndarray:
    """Starting nuisance values of `flight` (the model's `nuisance_parameters` order).

    **Arguments:**

    - `model`: the fitted model.
    - `flight`: the [`jaxflight.FlightData`][].
    - `case`: its case (fallback values from its initial state).
    - `config`: the configuration with the starting coefficients (default the case's).
    """
    config = case.config if config is None else config
    origin = 0.0 if model.fit_time_origin == "launch" else flight.time[0]
    guess = model.guess_nuisance(config, case.initial, flight.time - origin, dict(flight.values))
    return np.asarray(guess, dtype=float).reshape(len(model.nuisance_parameters))
