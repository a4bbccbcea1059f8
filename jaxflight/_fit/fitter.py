"""`fit`: multi-flight output-error (maximum-likelihood) identification of coefficients."""

import time as _time
from collections.abc import Mapping, Sequence

import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._case import Case
from .._models import MODELS, AbstractModel
from . import levenberg_marquardt as lm
from .data import RangeData
from .initial_guess import guess_initial_state, noise_scale
from .problem import (
    NUISANCE_NAMES,
    build_problem,
    check_channels,
    coefficient_values,
    expand_free,
    predict_and_jacobian_batch,
    with_coefficients,
)
from .report import FitResult, covariance_and_diagnostics, fit_quality

LOSSES = ("l2", "huber", "cauchy")
#: Tuning constants (in units of σ) of the robust losses: 95 % efficiency at the normal.
LOSS_CONSTANTS = {"huber": 1.345, "cauchy": 2.385}


def _robust_weights(u, loss, c):
    """IRLS weights ψ(u)/u of standardised residuals `u`."""
    a = np.abs(u)
    if loss == "huber":
        return np.where(a <= c, 1.0, c / np.maximum(a, 1e-300))
    if loss == "cauchy":
        return 1.0 / (1.0 + (u / c) ** 2)
    return np.ones_like(u)


def _periods(model, cases, names, theta0, nuisance0):
    """The model's time scale (s) per flight at the starting values, or `None`."""
    out = []
    for case, nu in zip(cases, nuisance0):
        scale = model.fit_time_scale(_config_with(model, case.config, names, theta0), nu)
        if scale is None:
            return None
        out.append(scale)
    return np.array(out)


def _fit_times(model, flight):
    """The flight's observation times from the model's fit time origin, s."""
    return flight.time if model.fit_time_origin == "launch" else flight.time - flight.time[0]


def _config_with(model, config, names, theta):
    return with_coefficients(model, config, names, jnp.asarray(theta))


def fit(
    data: RangeData,
    case: Case | None = None,
    *,
    free: Sequence[str] = ("Cma", "Cmgd2", "Clgd4"),
    guess: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float | None, float | None]] | None = None,
    model: AbstractModel | str | None = None,
    sigma: Mapping[str, float] | None = None,
    loss: str = "l2",
    loss_scale: float | None = None,
    n_starts: int = 1,
    start_spread: float = 0.3,
    seed: int = 0,
    windows: Sequence[float] | str = "auto",
    max_iter: int = 40,
    reweight_iter: int = 4,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int | None = None,
    aoa_limit: float | None = None,
    progress: bool = False,
) -> FitResult:
    """Fit aerodynamic coefficients to the observed motion of one or many flights.

    A multi-flight output-error (maximum-likelihood, Gaussian noise) fit, as aeroballistic
    ranges reduce data: the free coefficients are shared by all flights; each flight's
    initial state (the model's `nuisance_parameters`; yaw–roll models: `(ξ₀, ξ̇₀, φ₀, p₀)`
    at its first station, point mass: muzzle velocity and elevation) is a nuisance
    parameter. The observations are the model's `observable_channels` (yaw–roll: `alpha`,
    `beta`, `roll_angle`, `roll_rate`; point mass: radar `x`, `y`, `z`, `speed`). The
    model is integrated exactly ([`jaxflight.simulate`][]) and the Jacobian is exact
    (forward-mode autodiff through the ODE solve).

    **Arguments:**

    - `data`: [`jaxflight.RangeData`][] (see [`jaxflight.read_observations`][]).
    - `case`: the shared case (known coefficients, and starting values of the free ones
      in `[aero]`); default `data.case`. Flights with their own case use it for the
      known coefficients.
    - `free`: coefficients to fit, by case key (`jaxflight.COEFFICIENT_NAMES`, plus
      `trim` for the complex trim angle, fitted as `trim_re`, `trim_im`, and
      `<key>_factor` for a multiplier of the case's value or Mach table, starting at 1).
      The model must have the coefficient (point mass: `CD`, `CD_factor`).
    - `guess`: starting values overriding the case's `[aero]` values.
    - `bounds`: name → `(lower, upper)` (either may be `None`); steps are projected onto
      the box.
    - `model`: model instance or name (default the case's `[run] model`).
    - `sigma`: channel → σ (the channel's unit) for channels without per-row sigmas.
      Channels with neither get σ estimated from the residuals (per channel, pooled over
      flights), iterated with the fit: the maximum-likelihood estimate of the noise.
    - `loss`: `"l2"` (least squares), or `"huber"` / `"cauchy"` for data with outliers,
      by iteratively reweighted least squares on residuals standardised by σ.
      `loss_scale`: the robust tuning constant in σ (default 1.345 Huber, 2.385 Cauchy).
    - `n_starts`, `start_spread`, `seed`: multi-start: besides the given guess,
      `n_starts − 1` starts with each free coefficient scaled by `1 + start_spread·U(−1, 1)`;
      all starts run batched (vmapped) and the lowest cost wins.
    - `windows`: the data window grows in stages to avoid the local minima of long
      oscillatory records: `"auto"` uses 1.5, 3, 6, … of the model's shortest period
      (`fit_time_scale`; yaw–roll: the fastest epicyclic period at the starting
      coefficients; none for the point mass: all the data at once) and then all the data;
      or explicit window lengths, s. A first stage fits only the initial states on the
      first window.
    - `max_iter`: LM iterations per stage; `reweight_iter`: passes of noise/robust
      reweighting in the final stage.
    - `rtol`, `atol`, `max_steps`, `aoa_limit`: integration settings (defaults: these
      tolerances, the case's `[run]` step budget and angle limit).
    - `progress`: show a tqdm progress bar over the fit's stages (data windows and
      reweighting passes), with the best cost so far.

    **Returns:** a [`jaxflight.FitResult`][] with estimates, Cramér–Rao standard errors,
    correlations, residual statistics and identifiability warnings.
    """
    t_start = _time.perf_counter()
    if not isinstance(data, RangeData):
        raise TypeError(
            f"`data` must be RangeData (see read_observations), got {type(data).__name__}."
        )
    if case is not None:
        data = data.with_case(case)
    if loss not in LOSSES:
        raise ValueError(f"Unknown loss {loss!r}; use one of {', '.join(LOSSES)}.")
    if int(n_starts) != n_starts or n_starts < 1:
        raise ValueError(f"`n_starts` must be a positive integer, got {n_starts!r}.")
    names = expand_free(free)
    cases = [data.case_of(f) for f in data.flights]
    shared = data.case if data.case is not None else cases[0]
    if model is None:
        model = shared.model()
    elif isinstance(model, str):
        if model not in MODELS:
            raise ValueError(f"Unknown model {model!r}; known: {', '.join(MODELS)}.")
        model = MODELS[model]()
    check_channels(model, data.flights)
    theta0 = coefficient_values(model, shared.config, names)
    guess = dict(guess or {})
    for key, value in guess.items():
        target = ("trim_re", "trim_im") if key == "trim" else (key,)
        for t in target:
            if t not in names:
                raise ValueError(
                    f"`guess` names {key!r}, which is not in `free` ({', '.join(names)})."
                )
        if key == "trim":
            value = complex(value)
            theta0[names.index("trim_re")], theta0[names.index("trim_im")] = value.real, value.imag
        else:
            theta0[names.index(key)] = float(value)
    lower = np.full(len(names), -np.inf)
    upper = np.full(len(names), np.inf)
    for key, (lo, hi) in dict(bounds or {}).items():
        if key not in names:
            raise ValueError(
                f"`bounds` names {key!r}, which is not in `free` ({', '.join(names)})."
            )
        i = names.index(key)
        lower[i] = -np.inf if lo is None else float(lo)
        upper[i] = np.inf if hi is None else float(hi)
        if lower[i] >= upper[i]:
            raise ValueError(f"`bounds[{key!r}]` = ({lo}, {hi}) is empty.")
    if np.any(theta0 < lower) or np.any(theta0 > upper):
        raise ValueError(f"The starting values {dict(zip(names, theta0))} lie outside `bounds`.")
    if not np.all(np.isfinite(theta0)):
        raise ValueError(f"Starting values must be finite, got {dict(zip(names, theta0))}.")

    problem, cases = build_problem(
        data,
        names,
        model,
        sigma=dict(sigma or {}),
        rtol=rtol,
        atol=atol,
        max_steps=shared.run.max_steps if max_steps is None else max_steps,
        aoa_limit=shared.run.aoa_limit if aoa_limit is None else aoa_limit,
    )
    nf, k = len(data.flights), len(names)
    channels = tuple(model.observable_channels)
    nuisance_names = tuple(model.nuisance_parameters)
    q = len(nuisance_names)
    nuisance0 = np.stack(
        [
            guess_initial_state(model, f, c, _config_with(model, c.config, names, theta0))
            for f, c in zip(data.flights, cases)
        ]
    ).reshape(nf, q)

    # Flattened observed rows: everything below works on these m rows.
    observed = np.asarray(problem.observed)
    rows = np.flatnonzero(observed.ravel())
    y = np.asarray(problem.obs).ravel()[rows]
    has_sigma = np.asarray(problem.has_sigma).ravel()[rows]
    inv_sigma_given = np.asarray(problem.inv_sigma).ravel()[rows]
    chan_of_row = np.broadcast_to(np.arange(len(channels))[None, :, None], observed.shape).ravel()[
        rows
    ]
    flight_of_row = np.broadcast_to(np.arange(nf)[:, None, None], observed.shape).ravel()[rows]
    time_of_row = np.broadcast_to(np.asarray(problem.times)[:, None, :], observed.shape).ravel()[
        rows
    ]
    estimated = [c for j, c in enumerate(channels) if np.any((chan_of_row == j) & ~has_sigma)]
    m, n = rows.size, k + q * nf
    if m <= n:
        raise ValueError(
            f"Only {m} observations for {n} parameters ({k} coefficients + {q} initial-state "
            "values per flight): add stations or channels, or free fewer coefficients."
        )

    # Starting noise levels for channels without sigma: from fourth differences of the data.
    sigma_est = {}
    for j, c in enumerate(channels):
        if c in estimated:
            vals = [noise_scale(f.values[c]) for f in data.flights if c in f.values]
            vals = [v for v in vals if np.isfinite(v) and v > 0]
            sigma_est[c] = float(np.median(vals)) if vals else 1e-3

    def base_weights(sig):
        inv = inv_sigma_given.copy()
        for j, c in enumerate(channels):
            sel = (chan_of_row == j) & ~has_sigma
            if np.any(sel):
                inv[sel] = 1.0 / sig[c]
        return inv

    # Multi-start.
    rng = np.random.default_rng(seed)
    starts = [theta0]
    for _ in range(int(n_starts) - 1):
        starts.append(np.clip(theta0 * (1 + start_spread * rng.uniform(-1, 1, k)), lower, upper))
    b = len(starts)
    x0 = np.stack([np.concatenate([s, nuisance0.ravel()]) for s in starts])
    lo_all = np.concatenate([lower, np.full(q * nf, -np.inf)])
    hi_all = np.concatenate([upper, np.full(q * nf, np.inf)])

    def evaluate(x):
        theta = jnp.asarray(x[:, :k])
        nuis = jnp.asarray(x[:, k:].reshape(b, nf, q))
        pred, j_th, j_nu, codes = predict_and_jacobian_batch(problem, theta, nuis)
        pred = np.asarray(pred).reshape(b, -1)[:, rows]
        j_th = np.asarray(j_th).reshape(b, -1, k)[:, rows]
        j_nu = np.asarray(j_nu).reshape(b, nf, -1, q)
        jac = np.zeros((b, m, n))
        jac[:, :, :k] = j_th
        full_nu = j_nu.reshape(b, nf * len(channels) * problem.times.shape[1], q)[:, rows]
        for f in range(nf):
            sel = flight_of_row == f
            jac[:, sel, k + q * f : k + q * f + q] = full_nu[:, sel]
        ok = np.all(np.asarray(codes) == 0, axis=1) & np.all(np.isfinite(pred), axis=1)
        return pred, jac, ok

    # Stage windows (s, relative to each flight's first station).
    spans = np.array([_fit_times(model, f)[-1] for f in data.flights])
    if isinstance(windows, str):
        if windows != "auto":
            raise ValueError(
                f"`windows` must be 'auto' or a list of lengths in s, got {windows!r}."
            )
        per = _periods(model, cases, names, theta0, nuisance0)
        lengths, w_ = [], 1.5
        while per is not None and np.any(w_ * per < spans):
            lengths.append(w_ * per)
            w_ *= 2
    else:
        lengths = [np.full(nf, float(w)) for w in windows if float(w) < spans.max()]
    lengths.append(spans + 1.0)
    active_all = np.ones(n, bool)
    active_nuis = np.concatenate([np.zeros(k, bool), np.ones(q * nf, bool)])

    sig = dict(sigma_est)
    robust = np.ones((b, m))
    c_loss = LOSS_CONSTANTS.get(loss, 1.0) if loss_scale is None else float(loss_scale)

    def weights(window_len, sig, robust):
        inwin = time_of_row <= window_len[flight_of_row] + 1e-12
        return base_weights(sig)[None, :] * inwin[None, :] * np.sqrt(robust)

    def reweight(state, window_len, sig):
        """Update the estimated sigmas and robust weights from the current residuals."""
        inwin = time_of_row <= window_len[flight_of_row] + 1e-12
        best = int(np.argmin(state.cost))
        res = state.pred - y[None, :]
        new_sig = dict(sig)
        dof_factor = max(1.0 - n / max(np.sum(inwin), 1), 0.05)
        for j, c in enumerate(channels):
            if c not in estimated:
                continue
            sel = inwin & (chan_of_row == j) & ~has_sigma
            if np.sum(sel) < 3:
                continue
            r = res[best, sel]
            if loss == "l2":
                s2 = np.mean(r**2) / dof_factor
                new_sig[c] = float(np.sqrt(max(s2, 1e-300)))
            else:
                new_sig[c] = float(1.4826 * np.median(np.abs(r)) / np.sqrt(dof_factor))
        u = res * base_weights(new_sig)[None, :]
        new_robust = _robust_weights(u, loss, c_loss)
        return new_sig, new_robust

    reweighting = bool(estimated) or loss != "l2"
    n_stages = 1 + len(lengths) - 1 + (reweight_iter if reweighting else 1)
    bar = tqdm(total=n_stages, desc="fit", unit="stage", disable=not progress, leave=False)

    def advance(state, label):
        bar.set_postfix_str(f"{label}, cost {float(np.min(state.cost)):.4g}")
        bar.update()

    # Stage 0: initial states only, on the first window.
    state = lm.init(evaluate, x0, y, weights(lengths[0], sig, robust))
    state = lm.solve(
        state,
        evaluate,
        y,
        weights(lengths[0], sig, robust),
        active=active_nuis,
        lower=lo_all,
        upper=hi_all,
        max_iter=max_iter,
    )
    advance(state, "initial states")
    for wl in lengths:
        final = wl is lengths[-1]
        passes = reweight_iter if (final and reweighting) else 1
        for _ in range(passes):
            if reweighting:
                sig, robust = reweight(state, wl, sig)
            w = weights(wl, sig, robust)
            state = lm.reset(state, y, w)
            state = lm.solve(
                state,
                evaluate,
                y,
                w,
                active=active_all,
                lower=lo_all,
                upper=hi_all,
                max_iter=max_iter,
            )
            advance(state, f"window {float(np.max(wl)):.3g} s")
    bar.close()
    # One more noise/robust update so the reported sigmas match the final residuals.
    if estimated or loss != "l2":
        sig, robust = reweight(state, lengths[-1], sig)
        w = weights(lengths[-1], sig, robust)
        state = lm.reset(state, y, w)
        state = lm.solve(
            state, evaluate, y, w, active=active_all, lower=lo_all, upper=hi_all, max_iter=max_iter
        )
    w = weights(lengths[-1], sig, robust)

    cost = np.where(state.ok, state.cost, np.inf)
    best = int(np.argmin(cost))
    x = state.x[best]
    jw = w[best][:, None] * state.jac[best]
    cov, cond, rel, corr, warns, flagged = covariance_and_diagnostics(jw, names, x[:k])
    se_all = np.sqrt(np.diag(cov))
    dof = int(np.sum(w[best] > 0) - n)
    chi2 = float(state.cost[best] / max(dof, 1))
    converged = bool(state.converged[best] and state.ok[best])
    if not state.ok[best]:
        warns.insert(
            0,
            "the model run failed at the final estimates (diverged or max_steps); results are unreliable.",
        )
    elif not converged:
        warns.insert(
            0, f"not converged in {max_iter} iterations of the final stage; raise `max_iter`."
        )
    if b > 1:
        good = np.isfinite(cost)
        close = np.abs(cost[good] - cost[best]) <= 1e-6 * max(cost[best], 1.0)
        if np.sum(good) > 1 and np.any(~close):
            warns.append(
                f"{int(np.sum(~close))} of {b} starts ended in other local minima (higher cost); "
                "the best start is reported."
            )
    sigma_used = {}
    for j, c in enumerate(channels):
        sel = chan_of_row == j
        if not np.any(sel):
            continue
        if c in estimated:
            sigma_used[c] = sig[c]
        else:
            sigma_used[c] = float(np.median(1.0 / inv_sigma_given[sel]))
    if not estimated:
        basis = "given"
    elif all(c in estimated for c in sigma_used):
        basis = "estimated"
    else:
        basis = "mixed"

    # Per-flight histories for the report and the plots.
    pred_full = np.zeros(observed.size)
    pred_full[rows] = state.pred[best]
    pred_full = pred_full.reshape(observed.shape)
    times, obs_list, pred_list = [], [], []
    for i, f in enumerate(data.flights):
        nobs = f.time.size
        times.append(_fit_times(model, f))
        obs_list.append({c: f.values[c] for c in f.channels})
        pred_list.append({c: pred_full[i, channels.index(c), :nobs] for c in f.channels})
    rms, rms_c, theil, theil_c = fit_quality(data, times, obs_list, pred_list)

    return FitResult(
        names=names,
        estimates={nm: float(x[i]) for i, nm in enumerate(names)},
        std_errors={nm: float(se_all[i]) for i, nm in enumerate(names)},
        covariance=cov[:k, :k],
        correlation=corr,
        initial_states=x[k:].reshape(nf, q),
        initial_std_errors=se_all[k:].reshape(nf, q),
        initial_state_names=nuisance_names,
        initial_state_units=tuple(u.unit for u in model.nuisance_parameters.values()),
        converged=converged,
        iterations=int(state.iterations[best]),
        cost=float(state.cost[best]),
        dof=dof,
        chi2_reduced=chi2,
        sigma=sigma_used,
        sigma_basis=basis,
        rms=rms,
        rms_channel=rms_c,
        theil=theil,
        theil_channel=theil_c,
        condition_number=cond,
        singular_values=rel,
        warnings=tuple(warns),
        flagged=flagged,
        identifiable=not flagged,
        loss=loss,
        starts=[
            {"cost": float(cost[i]), "estimates": dict(zip(names, map(float, state.x[i, :k])))}
            for i in range(b)
        ],
        wall_time=_time.perf_counter() - t_start,
        flight_names=data.names,
        times=times,
        observed=obs_list,
        predicted=pred_list,
    )


__all__ = ["fit", "LOSSES", "NUISANCE_NAMES"]
