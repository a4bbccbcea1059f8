# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Choosing the fin cant with `jaxflight.optimize`, and why not on P(diverged) directly
#
# The resonance-mc case is the Table 1 missile of the cruciform paper (6000 m ISA 1976
# assumed: the paper's "6000 km" is a misprint), released without spin and spun up by its
# fin cant C_ℓ0 through roll–yaw resonance p = ω₁. The paper's design rule puts the steady
# spin at three times the nutation frequency, p_ss = 3ω₁(p_ss).
#
# 1. We find that fin cant with `jaxflight.optimize` (optax Adam, bounds by projection) on a
#    smooth objective built from linear theory, and check it against the closed form
#    `jaxflight.cl0_for_roll_rate`.
# 2. We then look at the tempting alternative, minimising the ensemble's P(diverged) (or a
#    smooth surrogate of it) over C_ℓ0 with pathwise gradients through the batched engine,
#    and compare those gradients with central differences.
#
# `JAXFLIGHT_QUICK=1` shrinks the ensemble part; figures go to `$JAXFLIGHT_FIGDIR`
# (default `notebooks/figures/`).

# %%
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

if os.environ.get("MPLBACKEND") is None and not os.environ.get("DISPLAY"):
    matplotlib.use("Agg")  # headless script run; Jupyter keeps its inline backend
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

import jaxflight as jf  # noqa: E402

# One convention in every notebook: JAXFLIGHT_QUICK=1 (any value but "" and "0") is quick
# mode; figures go to $JAXFLIGHT_FIGDIR, default the `figures/` folder beside the notebook
# (run as a script, or executed by jupytext in the notebook's folder).
HERE = Path(__file__).parent if "__file__" in globals() else Path.cwd()
QUICK = os.environ.get("JAXFLIGHT_QUICK", "0") not in ("", "0")
FIGDIR = Path(os.environ.get("JAXFLIGHT_FIGDIR", HERE / "figures"))
FIGDIR.mkdir(parents=True, exist_ok=True)
N, GRID = (256, 6) if QUICK else (2048, 15)

# %% [markdown]
# ## 1. The design rule as an optimisation problem
# Objective: (p_ss/ω₁(p_ss) − 3)², with p_ss the steady spin of the roll equation and ω₁
# Murphy's nutation frequency at that spin, both differentiable functions of C_ℓ0.

# %%
case = jf.load_case("resonance_mc")
vehicle, flight, aero = case.config.vehicle, case.config.flight, case.config.aero


def ratio_error(x):
    params = jf.Configuration(vehicle, flight, aero.replace(Cl0=x["Cl0"])).nondimensional()
    return (jf.frequency_ratio(params, jf.steady_pbar(params)) - 3.0) ** 2


result = jf.optimize(
    ratio_error, {"Cl0": 0.1}, bounds={"Cl0": (0.0, 0.3)}, optimizer=optax.adam(0.05), steps=500
)
closed_form = float(jf.cl0_for_roll_rate(case.config, jf.design_roll_rate(case.config, 3.0)))
print(result.message)
print(
    f"optimum C_l0 = {result.x['Cl0']:.6f} after {result.n_steps} steps; closed form {closed_form:.6f}"
)
assert abs(result.x["Cl0"] - closed_form) < 1e-6 * closed_form

# %% [markdown]
# ## 2. P(diverged) against C_ℓ0: a step function, and gradients that miss the steps
# The case's dispersion with the nutation amplitude limited to k₁ ~ U(0.02, 0.25) rad. For
# fixed draws, each sample either diverges or not, so P(diverged) is piecewise constant in
# C_ℓ0; a soft indicator S = mean σ((max α_T − 0.35 rad)/0.1) is differentiable, but a
# sample whose yaw is captured near resonance changes its max α_T abruptly with C_ℓ0.

# %%
dispersion = dict(case.dispersion, k1={"dist": "uniform", "low": 0.02, "high": 0.25})


def surrogate_and_p(out):
    soft = jnp.mean(jax.nn.sigmoid((out.max_total_aoa - 0.35) / 0.1))
    return jnp.stack([soft, jnp.mean(out.result == jf.RESULTS.code("diverged"))])


f, _ = jf.statistic_function(
    case, surrogate_and_p, wrt=("Cl0",), n_samples=N, seed=0, dispersion=dispersion
)
value_and_jac = jax.jit(lambda c: (f({"Cl0": c}), jax.jacfwd(lambda c: f({"Cl0": c})[0])(c)))
h = 1e-4
rows = []
for c in np.linspace(0.02, 0.16, GRID):
    (s, p), g = value_and_jac(jnp.asarray(c))
    fd = (
        float(value_and_jac(jnp.asarray(c + h))[0][0])
        - float(value_and_jac(jnp.asarray(c - h))[0][0])
    ) / (2 * h)
    rows.append((c, float(s), float(p), float(g), fd))
    print(
        f"C_l0 = {c:.3f}: P(diverged) = {p:.4f}, S = {s:.4f}, dS/dC_l0 pathwise {float(g):9.3g}, central difference {fd:9.3g}"
    )
rows = np.array(rows)
agree = np.isclose(rows[:, 3], rows[:, 4], rtol=0.1, atol=0.02)
print(
    f"pathwise gradient within 10 % of the central difference at {agree.sum()} of {len(rows)} points"
)

fig, axes = plt.subplots(1, 2, figsize=(11, 4))
axes[0].plot(rows[:, 0], rows[:, 2], "s-", label="P(diverged)")
axes[0].plot(rows[:, 0], rows[:, 1], "o-", label="surrogate S")
axes[0].axvline(closed_form, color="gray", lw=0.8, label="p_ss = 3ω₁")
axes[0].set(xlabel="fin cant C_ℓ0", ylabel=f"fraction of {N} samples")
axes[0].legend()
axes[1].semilogy(rows[:, 0], np.abs(rows[:, 3]), "o", label="|pathwise dS/dC_ℓ0|")
axes[1].semilogy(rows[:, 0], np.abs(rows[:, 4]) + 1e-6, "x", label="|central difference|")
axes[1].set(xlabel="fin cant C_ℓ0")
axes[1].legend()
for ax in axes:
    ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(FIGDIR / "fin_cant_design.png", dpi=110)

# %% [markdown]
# **Reading.** P(diverged) is the number a designer wants, but for fixed draws it moves in
# steps of 1/N and has no useful gradient; the table above shows how far it wanders between
# neighbouring fin cants. The surrogate's pathwise gradient is exact for the given samples
# only while no sample changes regime: check it against differences, as above, before
# trusting a descent. (A first measurement of this comparison, 1024 samples at 15 fin cants,
# disagreed at 6 of the 15 points, by orders of magnitude near C_ℓ0 = 0.15–0.16 where samples
# approach the Magnus-critical spin; it was made before `statistic_function` took the step of
# the engine's error control and has not been repeated since: the table printed above is the
# evidence.) Gradient-based design on an ensemble through resonance needs a smoother statistic,
# or smoothing over C_ℓ0
# (dispersing C_ℓ0 itself); smooth objectives such as the design rule of part 1, or
# trajectory quantities away from such thresholds, are what `jaxflight.optimize` is for.
print("figures in", FIGDIR)
