"""The output-error model of a multi-flight fit: predictions and their exact Jacobian.

Parameters are the shared free coefficients `theta` (k,) and, per flight, the model's
nuisance initial-state values `nuisance[f]` (q,) (`AbstractModel.nuisance_parameters`;
for the yaw–roll models the direct initial state `(Re ξ₀, Im ξ₀, Re ξ̇₀, Im ξ̇₀, φ₀, p₀)`,
rad, rad/s, at the flight's first observation time). Predictions are the model's
`observable_channels` (`AbstractModel.channel_values`) at the observation times.
"""

from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int, PyTree

from .._aerodynamics import COEFFICIENT_NAMES, AbstractCoefficient
from .._case import FACTOR_SUFFIX, scaled_coefficient
from .._models import AbstractModel, AbstractYawRollModel
from .._results import RESULTS
from .._simulate import simulate
from .data import check_fittable

#: Names the fitter accepts in `free`: the case keys, `trim` (two real parameters) and
#: `<key>_factor`, a multiplier of the case's value or Mach table of `<key>` (from 1).
FREE_NAMES: tuple[str, ...] = (
    *COEFFICIENT_NAMES,
    "trim",
    *(n + FACTOR_SUFFIX for n in COEFFICIENT_NAMES),
)
#: Names of the yaw–roll family's per-flight nuisance parameters (direct initial state).
NUISANCE_NAMES: tuple[str, ...] = tuple(AbstractYawRollModel.nuisance_parameters)
NUISANCE_UNITS: tuple[str, ...] = tuple(
    q.unit for q in AbstractYawRollModel.nuisance_parameters.values()
)
#: Result codes of a usable prediction: the run reached the last observation (a
#: trajectory that has not landed by then ends with `max_duration`).
_OK_RESULTS = (int(RESULTS.successful), int(RESULTS.max_duration))


def expand_free(free: Sequence[str]) -> tuple[str, ...]:
    """Parameter names of a `free` list: each coefficient once, `trim` as `trim_re`, `trim_im`."""
    out = []
    for name in free:
        if name not in FREE_NAMES:
            import difflib

            close = difflib.get_close_matches(name, FREE_NAMES, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ValueError(
                f"Unknown coefficient {name!r} in `free`.{hint} Use case keys: "
                f"{', '.join(FREE_NAMES)}."
            )
        names = ("trim_re", "trim_im") if name == "trim" else (name,)
        for n in names:
            if n in out:
                raise ValueError(f"Coefficient {name!r} is listed twice in `free`.")
            out.append(n)
    if not out:
        raise ValueError("`free` is empty: name at least one coefficient to fit.")
    return tuple(out)


def coefficient_values(model: AbstractModel, config, names: Sequence[str]) -> np.ndarray:
    """Current values of the named parameters in `config` (plain numbers only)."""
    out = []
    for n in names:
        if n in ("trim_re", "trim_im"):
            t = complex(np.asarray(model.fit_coefficient(config, "trim")))
            out.append(t.real if n == "trim_re" else t.imag)
            continue
        if n.endswith(FACTOR_SUFFIX):
            base = n.removesuffix(FACTOR_SUFFIX)
            if model.fit_coefficient(config, base) is None:
                raise ValueError(f"Cannot fit {n!r}: the case leaves {base!r} unset (None).")
            out.append(1.0)
            continue
        v = model.fit_coefficient(config, n)
        if v is None:
            raise ValueError(
                f"Cannot fit {n!r}: the case leaves it unset (None); give a starting value in "
                "[aero] or in `guess`."
            )
        if isinstance(v, AbstractCoefficient):
            raise ValueError(
                f"Cannot fit {n!r}: the case gives it as a Mach table; fit a constant (replace the "
                f"table by a number), fit the table's scale `{n}{FACTOR_SUFFIX}`, or hold it fixed."
            )
        out.append(float(np.asarray(v)))
    return np.asarray(out, dtype=float)


def with_coefficients(model: AbstractModel, config, names: Sequence[str], theta):
    """`config` with the named parameters set from the vector `theta` (traceable)."""
    changes = {}
    trim = None
    for i, n in enumerate(names):
        if n in ("trim_re", "trim_im"):
            nominal = jnp.asarray(model.fit_coefficient(config, "trim"))
        if n == "trim_re":
            trim = (theta[i], trim[1] if trim else jnp.imag(nominal))
        elif n == "trim_im":
            trim = (trim[0] if trim else jnp.real(nominal), theta[i])
        elif n.endswith(FACTOR_SUFFIX):
            base = n.removesuffix(FACTOR_SUFFIX)
            nominal = changes.get(base, model.fit_coefficient(config, base))
            changes[base] = scaled_coefficient(nominal, theta[i])
        else:
            changes[n] = theta[i]
    if trim is not None:
        changes["trim"] = trim[0] + 1j * trim[1]
    return model.with_fit_coefficients(config, changes)


class FitProblem(eqx.Module):
    """Arrays of a multi-flight fit, padded to a common number of stations.

    **Fields** (`F` flights, `C` the model's observable channels, `n` stations):

    - `configs`: the per-flight [`jaxflight.Configuration`][]s stacked along a leading
      axis (known coefficients; the free ones are overwritten by `theta`).
    - `times`: observation times, s, (F, n), from the model's `fit_time_origin` (each
      flight's first station, or the launch); padding repeats the last time.
    - `initials`: the per-flight initial states of the cases, stacked (the fields the
      nuisance values do not set).
    - `obs`: observations (F, C, n), 0 where unobserved.
    - `observed`: (F, C, n) bool, False for padding, missing values and absent channels.
    - `inv_sigma`: (F, C, n), 1/σ where σ was given, else 0 (see `has_sigma`).
    - `has_sigma`: (F, C, n) bool, True where the data gave σ.
    - static: `model`, `names` (free parameter names), `duration` (s), `rtol`, `atol`,
      `max_steps`, `aoa_limit`.
    """

    configs: PyTree
    initials: PyTree
    times: Float[Array, "F n"]
    obs: Float[Array, "F C n"]
    observed: Array
    inv_sigma: Float[Array, "F C n"]
    has_sigma: Array
    model: AbstractModel = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    duration: float = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    aoa_limit: float = eqx.field(static=True)

    @property
    def num_flights(self) -> int:
        return int(self.times.shape[0])

    @property
    def num_coefficients(self) -> int:
        return len(self.names)


def _predict_one(problem: FitProblem, config, initial, times, theta, nuis):
    model = problem.model
    cfg = with_coefficients(model, config, problem.names, theta)
    initial = model.initial_from_nuisance(nuis, initial)
    sol = simulate(
        problem.model,
        cfg,
        initial,
        duration=problem.duration,
        ts=times,
        rtol=problem.rtol,
        atol=problem.atol,
        max_steps=problem.max_steps,
        aoa_limit=problem.aoa_limit,
        adjoint=diffrax.ForwardMode(),
    )
    pred = model.channel_values(sol)
    ok = jnp.any(jnp.asarray(sol.result) == jnp.asarray(_OK_RESULTS))
    return pred, jnp.where(ok, 0, sol.result)


def _predict_jac_one(problem, config, initial, times, theta, nuis):
    def f(th, nu):
        pred, code = _predict_one(problem, config, initial, times, th, nu)
        return pred, (pred, code)

    (j_th, j_nu), (pred, code) = jax.jacfwd(f, argnums=(0, 1), has_aux=True)(theta, nuis)
    return pred, j_th, j_nu, code


@eqx.filter_jit
def predict(problem: FitProblem, theta, nuisance):
    """Model predictions (F, C, n) and result codes (F,) at `theta` (k,), `nuisance` (F, q).

    Codes are 0 where the run reached the last observation time (`successful`, or
    `max_duration` for a trajectory that had not landed), else the run's code."""
    return jax.vmap(_predict_one, in_axes=(None, 0, 0, 0, None, 0))(
        problem, problem.configs, problem.initials, problem.times, theta, nuisance
    )


def _predict_jac_all(problem, theta, nuisance):
    return jax.vmap(_predict_jac_one, in_axes=(None, 0, 0, 0, None, 0))(
        problem, problem.configs, problem.initials, problem.times, theta, nuisance
    )


@eqx.filter_jit
def predict_and_jacobian(
    problem: FitProblem, theta: Float[Array, " k"], nuisance: Float[Array, "F q"]
) -> tuple[
    Float[Array, "F C n"], Float[Array, "F C n k"], Float[Array, "F C n q"], Int[Array, " F"]
]:
    """Predictions, their exact Jacobians (forward mode through the ODE solve) and codes.

    The Jacobian is block-sparse: flight f depends on `theta` and on its own
    `nuisance[f]` only, so each flight takes k + q forward-mode tangents.
    """
    return _predict_jac_all(problem, theta, nuisance)


@eqx.filter_jit
def predict_and_jacobian_batch(problem: FitProblem, theta, nuisance):
    """[`predict_and_jacobian`][] vmapped over a leading batch axis (starts or data sets).

    `problem` may itself carry a batch axis on `obs`-like arrays only through the
    caller; here only `theta` (B, k) and `nuisance` (B, F, q) are batched.
    """
    return jax.vmap(_predict_jac_all, in_axes=(None, 0, 0))(problem, theta, nuisance)


def stack_configs(configs: Sequence[PyTree]) -> PyTree:
    """Stack per-flight configurations (or initial states) along a new leading axis."""
    leaves = [
        jax.tree.map(
            lambda x: jnp.asarray(
                x, dtype=jnp.result_type(complex if np.iscomplexobj(x) else float)
            ),
            c,
        )
        for c in configs
    ]
    try:
        return jax.tree.map(lambda *x: jnp.stack(x), *leaves)
    except (ValueError, TypeError) as e:
        raise ValueError(
            "The flights' cases differ in structure (e.g. a coefficient given as a Mach table "
            f"in one case and as a number in another, or tables of different lengths): {e}"
        ) from None


def check_channels(model: AbstractModel, flights) -> None:
    """`ValueError` unless `model` can be fitted and predicts every observed channel."""
    check_fittable(model)
    channels = tuple(model.observable_channels)
    for f in flights:
        extra = [c for c in f.values if c not in channels]
        if extra:
            raise ValueError(
                f"Flight {f.name!r} observes {', '.join(map(repr, extra))}, which model "
                f"{model.name!r} does not predict; its observable channels: "
                f"{', '.join(channels)}. Fit with the flight's model, or drop the channel."
            )


def build_problem(
    data,
    names: tuple[str, ...],
    model: AbstractModel,
    *,
    sigma: dict[str, float] | None,
    rtol: float,
    atol: float,
    max_steps: int,
    aoa_limit: float,
) -> tuple[FitProblem, list]:
    """Pad a [`jaxflight.RangeData`][] into a `FitProblem`; also returns the flights' cases.

    Raises `ValueError` when the model cannot be fitted or a flight observes a channel
    the model does not declare (naming the model's channels)."""
    check_fittable(model)
    channels = tuple(model.observable_channels)
    sigma = dict(sigma or {})
    for c, s in sigma.items():
        if c not in channels:
            raise ValueError(
                f"`sigma` names unknown channel {c!r}; known: {', '.join(channels)} (the "
                f"observable channels of model {model.name!r})."
            )
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"`sigma[{c!r}]` must be finite and > 0, got {s!r}.")
    flights = data.flights
    cases = [data.case_of(f) for f in flights]
    nmax = max(f.time.size for f in flights)
    check_channels(model, flights)
    launch = model.fit_time_origin == "launch"
    for f in flights:
        if launch and f.time[0] < 0:
            raise ValueError(
                f"Flight {f.name!r}: model {model.name!r} counts observation times from the "
                f"launch (t = 0); the first time is {f.time[0]!r} s < 0."
            )
    nf, nc = len(flights), len(channels)
    times = np.zeros((nf, nmax))
    obs = np.zeros((nf, nc, nmax))
    observed = np.zeros((nf, nc, nmax), bool)
    inv_sigma = np.zeros((nf, nc, nmax))
    has_sigma = np.zeros((nf, nc, nmax), bool)
    for i, f in enumerate(flights):
        n = f.time.size
        t = f.time if launch else f.time - f.time[0]
        times[i, :n] = t
        times[i, n:] = t[-1]
        for j, c in enumerate(channels):
            if c not in f.values:
                continue
            v = f.values[c]
            ok = np.isfinite(v)
            obs[i, j, :n] = np.where(ok, v, 0.0)
            observed[i, j, :n] = ok
            if c in f.sigma:
                inv_sigma[i, j, :n] = np.where(ok, 1.0 / f.sigma[c], 0.0)
                has_sigma[i, j, :n] = ok
            elif c in sigma:
                inv_sigma[i, j, :n] = np.where(ok, 1.0 / sigma[c], 0.0)
                has_sigma[i, j, :n] = ok
    configs = stack_configs([c.config for c in cases])
    # Each case's initial state in the model's fit form (one type for all flights).
    initials = stack_configs(
        [
            model.initial_from_nuisance(model.nuisance_from_initial(c.config, c.initial), c.initial)
            for c in cases
        ]
    )
    duration = float(times.max())
    problem = FitProblem(
        configs=configs,
        initials=initials,
        times=jnp.asarray(times),
        obs=jnp.asarray(obs),
        observed=jnp.asarray(observed),
        inv_sigma=jnp.asarray(inv_sigma),
        has_sigma=jnp.asarray(has_sigma),
        model=model,
        names=names,
        duration=duration,
        rtol=float(rtol),
        atol=float(atol),
        max_steps=int(max_steps),
        aoa_limit=float(aoa_limit),
    )
    return problem, cases
