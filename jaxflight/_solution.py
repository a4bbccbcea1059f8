"""The result of [`jaxflight.simulate`][]."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Complex, Float, Int

from ._results import RESULTS


class FlightSolution(eqx.Module):
    """Time histories of one run (or, under `vmap`, of a batch of runs).

    **Fields** (`n` save times; SI units; non-rolling frame):

    - `time`: t, s. `arclength`: s, calibers.
    - `xi`: complex angle of attack ξ = β + iα, rad. `xi_rate`: dξ/dt, rad/s.
    - `roll_angle`: φ, rad (unwrapped). `roll_rate`: p, rad/s.
    - `p_over_omega1`: p/ω₁ with ω₁ the nutation frequency (eq. 3.8) at the current spin.
    - `valid`: True where the save time was reached; after a stop (`diverged`, failure)
      the remaining entries hold the state at the stop.
    - `result`: the integer code (int32 array) of the run's [`jaxflight.RESULTS`][] item,
      as every solution and batched output stores it (so runs stack, and files and JSON
      keep the codes): `RESULTS.name(sol.result)`, `sol.result_name`, or compare as
      `RESULTS.item(sol.result) == RESULTS.diverged` (or `sol.result ==
      RESULTS.code(RESULTS.diverged)`). `stop_time`: time (s) at which the integration
      ended (the duration when successful).
    - `state`: the model's raw state at each save time, shape (n, state).
    - `stats`: the solver's statistics (`num_steps`, `num_accepted_steps`,
      `num_rejected_steps`, `max_steps`).
    - `stop_state`: the raw state where the integration ended (the final time, or the
      stop event), whatever the save grid. `stop_xi` (rad), `stop_xi_rate` (rad/s),
      `stop_roll_angle` (rad), `stop_roll_rate` (rad/s): the same state observed, at
      `stop_time`. Use these, not the last save point, for final values: with a coarse
      save grid the last save point can lie far before the stop.
    """

    time: Float[Array, " n"]
    arclength: Float[Array, " n"]
    xi: Complex[Array, " n"]
    xi_rate: Complex[Array, " n"]
    roll_angle: Float[Array, " n"]
    roll_rate: Float[Array, " n"]
    p_over_omega1: Float[Array, " n"]
    valid: Bool[Array, " n"]
    result: Int[Array, ""]
    stop_time: Float[Array, ""]
    state: Float[Array, "n k"]
    stats: dict
    stop_state: Float[Array, " k"]
    stop_xi: Complex[Array, ""]
    stop_xi_rate: Complex[Array, ""]
    stop_roll_angle: Float[Array, ""]
    stop_roll_rate: Float[Array, ""]

    @property
    def beta(self):
        """β = Re ξ, rad (sideslip-like component)."""
        return jnp.real(self.xi)

    @property
    def alpha(self):
        """α = Im ξ, rad."""
        return jnp.imag(self.xi)

    @property
    def beta_rate(self):
        """d(Re ξ)/dt, rad/s."""
        return jnp.real(self.xi_rate)

    @property
    def alpha_rate(self):
        """d(Im ξ)/dt, rad/s."""
        return jnp.imag(self.xi_rate)

    @property
    def total_aoa(self):
        """Total angle of attack α_T = |ξ|, rad."""
        return jnp.abs(self.xi)

    @property
    def result_name(self) -> str:
        """Name of the (concrete, unbatched) result code."""
        return RESULTS.name(self.result)

    @property
    def succeeded(self):
        """True where the run reached its final time."""
        return self.result == RESULTS.code(RESULTS.successful)

    # Conveniences mirroring `jaxflight simulate` (the writers live in `_output.py`).

    def _check_single(self, what: str) -> None:
        if jnp.ndim(self.result) != 0:
            raise ValueError(
                f"FlightSolution.{what}() needs one run, got a batch of shape "
                f"{jnp.shape(self.result)}; pick one with jax.tree.map(lambda x: x[i], sol)."
            )

    def summary(self) -> dict:
        """The run's summary, as printed by `jaxflight simulate --json`.

        Keys include `result`, `max_total_aoa_deg` (deg) and `time_of_max_total_aoa` (s),
        `final_roll_rate` (rad/s), `final_p_over_omega1`, step counts. One run only.
        """
        from ._output import summary

        self._check_single("summary")
        return summary(self)

    def to_csv(self, path):
        """Write the histories (`time` s, angles rad, rates rad/s) to CSV; returns the path.

        The columns and units are those of `jaxflight simulate --out FILE.csv`.
        """
        return self._write(path, ".csv", None, "to_csv")

    def to_netcdf(self, path, *, attrs: dict | None = None):
        """Write the histories to netCDF (units as variable attributes); returns the path.

        As `jaxflight simulate --out FILE.nc`; `attrs` become global attributes.
        """
        return self._write(path, ".nc", attrs, "to_netcdf")

    def _write(self, path, suffix, attrs, what):
        from pathlib import Path

        from ._output import write_history

        self._check_single(what)
        if Path(path).suffix != suffix:
            raise ValueError(f"{what}: the file name {str(path)!r} must end in {suffix}.")
        return write_history(self, path, attrs=attrs)

    def plot(self, path=None, *, title: str = ""):
        """Plot α_T(t) (deg), p(t) (rad/s) and the ξ-plane trace (deg).

        With `path`, writes the image (as `jaxflight simulate --plot`) and returns the
        path; with `path=None`, returns the matplotlib `Figure` (shown inline in notebooks).
        """
        from ._output import plot_run, run_figure

        self._check_single("plot")
        if path is None:
            return run_figure(self, title=title)
        return plot_run(self, path, title=title)
