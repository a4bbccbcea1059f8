"""Levenberg–Marquardt on an exact Jacobian, batched over independent starts.

`init(...) -> state`, `step(state, ...) -> state`: nothing mutates. The expensive part —
the predictions and their forward-mode Jacobian through the ODE solves of every flight
and every start — is one jitted, vmapped JAX call per iteration (`evaluate`); the
k + 6F-sized normal equations are solved here in float64 NumPy, which keeps the
block-sparse assembly, the IRLS reweighting and the bound projection simple.

Why not `optimistix.LevenbergMarquardt`: it differentiates the whole residual with
respect to the whole parameter vector (k + 6F forward tangents per flight instead of
k + 6, 5–10× the work for 8 flights) and offers no hook to reweight residuals between
iterations (robust IRLS, residual-based noise estimates, growing data windows).

Damping follows Marquardt's scaling `(JᵀJ + λ diag JᵀJ) δ = −Jᵀr`, which makes the
steps invariant to the units of the parameters, with Nielsen's λ update.
"""

import dataclasses
from collections.abc import Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class LMState:
    """State of a batch of B Levenberg–Marquardt runs (NumPy arrays, leading axis B).

    - `x` (B, n) parameters; `pred` (B, m) model outputs; `jac` (B, m, n) their Jacobian;
      `ok` (B,) whether the model run succeeded.
    - `cost` (B,) `‖w ⊙ (pred − y)‖²` at `x` under the current weights.
    - `lam`, `nu` (B,) damping and its growth factor; `done`, `converged` (B,) flags;
      `iterations` (B,) accepted + rejected steps taken.
    """

    x: np.ndarray
    pred: np.ndarray
    jac: np.ndarray
    ok: np.ndarray
    cost: np.ndarray
    lam: np.ndarray
    nu: np.ndarray
    done: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def weighted_cost(pred, y, w):
    r = w * (pred - y)
    return np.sum(r * r, axis=-1)


def init(
    evaluate: Evaluate, x0: np.ndarray, y: np.ndarray, w: np.ndarray, *, lam0: float = 1e-3
) -> LMState:
    """Evaluate the model at the starts `x0` (B, n) and set up the iteration."""
    x0 = np.asarray(x0, dtype=float)
    pred, jac, ok = evaluate(x0)
    return reset(
        LMState(
            x=x0,
            pred=pred,
            jac=jac,
            ok=ok,
            cost=np.zeros(x0.shape[0]),
            lam=np.full(x0.shape[0], lam0),
            nu=np.full(x0.shape[0], 2.0),
            done=np.zeros(x0.shape[0], bool),
            converged=np.zeros(x0.shape[0], bool),
            iterations=np.zeros(x0.shape[0], int),
        ),
        y,
        w,
        lam0=lam0,
    )


def reset(state: LMState, y, w, *, lam0: float = 1e-3) -> LMState:
    """Restart the iteration from `state.x` under new weights `w` (no model evaluation)."""
    cost = np.where(state.ok, weighted_cost(state.pred, y, w), np.inf)
    b = state.x.shape[0]
    return dataclasses.replace(
        state,
        cost=cost,
        lam=np.full(b, lam0),
        nu=np.full(b, 2.0),
        done=~np.isfinite(cost),
        converged=np.zeros(b, bool),
    )


def _solve_step(jac, r, lam, active):
    n = jac.shape[-1]
    a = jac.T @ jac
    g = jac.T @ r
    d = np.diag(a).copy()
    dmax = d.max() if d.size else 1.0
    d = np.maximum(d, 1e-12 * max(dmax, 1e-300))
    lhs = a + lam * np.diag(d)
    idx = np.flatnonzero(active)
    step = np.zeros(n)
    try:
        step[idx] = np.linalg.solve(lhs[np.ix_(idx, idx)], -g[idx])
    except np.linalg.LinAlgError:
        step[idx] = np.linalg.lstsq(lhs[np.ix_(idx, idx)], -g[idx], rcond=None)[0]
    predicted = -(2 * step @ g + step @ a @ step)
    return step, predicted, g, d


def step(
    state: LMState,
    evaluate: Evaluate,
    y: np.ndarray,
    w: np.ndarray,
    *,
    active: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    ftol: float = 1e-10,
    gtol: float = 1e-9,
    max_lam: float = 1e14,
) -> LMState:
    """One Levenberg–Marquardt step for every run not yet done.

    **Arguments:** `y` (m,) observations; `w` (B, m) or (m,) square-root weights;
    `active` (n,) which parameters move; `lower`, `upper` (n,) bounds (the trial point
    is projected onto them).
    """
    b, n = state.x.shape
    w = np.broadcast_to(w, state.pred.shape)
    trial = state.x.copy()
    info = []
    for i in range(b):
        if state.done[i]:
            info.append(None)
            continue
        jw = w[i][:, None] * state.jac[i]
        r = w[i] * (state.pred[i] - y)
        s, predicted, g, d = _solve_step(jw, r, state.lam[i], active)
        trial[i] = np.clip(state.x[i] + s, lower, upper)
        # Scaled gradient: first-order optimality of the active parameters.
        gscaled = np.max(
            np.abs(g[active]) / np.sqrt(d[active] * max(state.cost[i], 1e-300)), initial=0.0
        )
        info.append((predicted, gscaled))
    pending = ~state.done
    if not np.any(pending):
        return state
    pred_t, jac_t, ok_t = evaluate(trial)
    cost_t = np.where(ok_t, weighted_cost(pred_t, y, w), np.inf)
    x, pred, jac, ok = state.x.copy(), state.pred.copy(), state.jac.copy(), state.ok.copy()
    cost, lam, nu = state.cost.copy(), state.lam.copy(), state.nu.copy()
    done, conv, its = state.done.copy(), state.converged.copy(), state.iterations.copy()
    for i in range(b):
        if info[i] is None:
            continue
        predicted, gscaled = info[i]
        its[i] += 1
        if gscaled < gtol:
            done[i] = conv[i] = True
            continue
        actual = cost[i] - cost_t[i]
        rho = actual / predicted if predicted > 0 else -1.0
        if np.isfinite(cost_t[i]) and rho > 1e-4:
            small = actual <= ftol * cost[i]
            x[i], pred[i], jac[i], ok[i], cost[i] = (
                trial[i],
                pred_t[i],
                jac_t[i],
                ok_t[i],
                cost_t[i],
            )
            lam[i] *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
            nu[i] = 2.0
            if small:
                done[i] = conv[i] = True
        else:
            if (
                np.isfinite(cost_t[i])
                and 0 <= -actual <= ftol * cost[i]
                and predicted <= ftol * cost[i]
            ):
                done[i] = conv[i] = True
                continue
            lam[i] *= nu[i]
            nu[i] *= 2.0
            if lam[i] > max_lam:
                done[i] = True
    return LMState(x, pred, jac, ok, cost, lam, nu, done, conv, its)


def solve(
    state: LMState,
    evaluate: Evaluate,
    y,
    w,
    *,
    active,
    lower,
    upper,
    max_iter: int = 50,
    ftol: float = 1e-10,
    gtol: float = 1e-9,
) -> LMState:
    """Iterate [`step`][] until every run is done or `max_iter` steps were taken."""
    for _ in range(max_iter):
        if np.all(state.done):
            break
        state = step(
            state, evaluate, y, w, active=active, lower=lower, upper=upper, ftol=ftol, gtol=gtol
        )
    return state
