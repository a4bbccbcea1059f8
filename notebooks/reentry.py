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
# # Re-entry roll dynamics: multiple scales, the model and a 6-DOF
#
# Nayfeh's note on re-entry roll dynamics, Fig. 1 case (`reentry_fig1`): a slender body
# with a 0.03 in c.g. offset and a 0.15° trim enters at 20,000 ft/s from 100 kft. We
# compare the roll rate of the multiple-scales solution (eqs. 9–12 and 10) with the
# integrated `reentry` model (eqs. 1–3) and with a rigid-body 6-DOF in body axes written
# below (gravity off, the same inputs, the c.g. offset carried as a moment arm of the
# whole aerodynamic force); the angle-of-attack envelope (21) with the integrated one; and
# a Monte Carlo of roll lock-in over c, α_t and p₀. `docs/reentry.md` has the equations.
# `JAXFLIGHT_QUICK=1` uses fewer samples; figures go to `$JAXFLIGHT_FIGDIR`.

# %%
import os
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import jaxflight as jf  # noqa: E402
from jaxflight import reentry_multiple_scales  # noqa: E402

# One convention in every notebook: JAXFLIGHT_QUICK=1 (any value but "" and "0") is quick
# mode; figures go to $JAXFLIGHT_FIGDIR, default the `figures/` folder beside the notebook.
HERE = pathlib.Path(__file__).parent if "__file__" in globals() else pathlib.Path.cwd()
QUICK = os.environ.get("JAXFLIGHT_QUICK", "0") not in ("", "0")
FIGDIR = pathlib.Path(os.environ.get("JAXFLIGHT_FIGDIR", HERE / "figures"))
FIGDIR.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The Fig. 1 case
# The note's nondimensional groups, from the SI case.

# %%
case = jf.load_case("reentry_fig1")
cfg = case.config
sc = jf.reentry_scales(cfg)
print(
    f"T = {float(sc.time_unit):.4f} s, ε = {float(sc.epsilon):.4g}, "
    f"B = {float(sc.ballistic_coefficient):.1f} kg/m², γ = {float(sc.gamma):.4f}, "
    f"ν = {float(sc.nu):.1f}, 2B sinθ/(ρ_s H) = {float(sc.density_rate):.3f}"
)
DURATION = 23.5  # s; the ground is reached at ≈ 23.7 s
ts = np.linspace(0.0, DURATION, 4701)  # 5 ms: resolves the yaw cycles (≥ 70 ms)
# An initial yaw of 1.5° on top of the trim, so that the envelope (21) has work to do.
init = jf.ReentryInitialState(roll_rate=2.0, xi=1j * (cfg.aero.trim[1] + np.radians(1.5)))
sol = jf.simulate(jf.Reentry(), cfg, init, duration=DURATION, ts=ts, rtol=1e-10, atol=1e-12)
ms = reentry_multiple_scales(cfg, init, ts)
p_num = np.asarray(sol.roll_rate)
p_ms = np.asarray(ms.roll_rate)
print(
    f"roll rate: {p_num[0]:.2f} → max {p_num.max():.2f} → {p_num[-1]:.2f} rad/s; "
    f"max |p − p_MS| = {np.max(np.abs(p_num - p_ms)):.2e} rad/s "
    f"(p₀ alone: {np.max(np.abs(p_num - np.asarray(ms.slow_roll_rate))):.2e}); "
    f"max k = p₀/p_c = {float(np.max(ms.k)):.3f}"
)


# %% [markdown]
# ## A body-axis 6-DOF with the same inputs (gravity off)
# Velocity (u, v, w) and rates (p, q, r) in body axes about the c.g., an attitude
# quaternion and the altitude. The c.g. lies c along body +y, so the aerodynamic force
# acting on the axis adds the moment (−cZ, 0, cX): the roll torque of the note's eq. 2 and
# a yaw moment of the drag that eq. 3 leaves out (it shifts β's trim by
# c C_D/(d |C_mα|) ≈ 0.027°, and leaves the roll rate alone to first order).


# %%
def body_axis_6dof(t, y, r):
    u, v, w, p, q, rr, q0, q1, q2, q3, h = y
    V = np.sqrt(u * u + v * v + w * w)
    qbar = 0.5 * r["rho_s"] * np.exp(-h / r["H"]) * V**2
    A, d, m, I, Ix, c = r["A"], r["d"], r["m"], r["I"], r["Ix"], r["c"]
    X = -qbar * A * r["CD"]
    Y = -qbar * A * r["CNa"] * v / V
    Z = -qbar * A * r["CNa"] * w / V
    L = qbar * A * d * (r["Cl0"] + r["Clp"] * p * d / V) - c * Z
    My = qbar * A * d * (r["Cma"] * (w / u - r["at"]) + r["Cmq"] * q * d / V)
    Nz = qbar * A * d * (-r["Cma"] * (v / u - r["bt"]) + r["Cmq"] * rr * d / V) + c * X
    down = (
        2 * (q1 * q3 - q0 * q2) * u
        + 2 * (q2 * q3 + q0 * q1) * v
        + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * w
    )
    return [
        X / m - (q * w - rr * v),
        Y / m - (rr * u - p * w),
        Z / m - (p * v - q * u),
        L / Ix,
        (My - (Ix - I) * rr * p) / I,
        (Nz - (I - Ix) * p * q) / I,
        0.5 * (-p * q1 - q * q2 - rr * q3),
        0.5 * (p * q0 + rr * q2 - q * q3),
        0.5 * (q * q0 - rr * q1 + p * q3),
        0.5 * (rr * q0 + q * q1 - p * q2),
        -down,
    ]


v, a, e = cfg.vehicle, cfg.aero, cfg.entry
raw = dict(
    d=v.diameter, A=np.pi * v.diameter**2 / 4, m=v.mass, I=v.Iy, Ix=v.Ix, c=cfg.cg_offset,
    rho_s=e.sea_level_density, H=e.scale_height, CD=a.CD, CNa=a.CNa, Cma=a.Cma, Cmq=a.Cmq,
    Clp=a.Clp, Cl0=a.Cl0, bt=a.trim[0], at=a.trim[1],
)  # fmt: skip
alpha0 = float(np.imag(init.xi))
u0 = e.speed
qbar0 = 0.5 * e.sea_level_density * np.exp(-e.altitude / e.scale_height) * u0**2
Q0 = qbar0 * raw["A"] * a.CNa / (v.mass * u0 * np.sqrt(1 + alpha0**2))
drag0 = qbar0 * raw["A"] * a.CD / v.mass
omega0 = -1j * (2j + Q0 - drag0 / u0) * 1j * alpha0  # q + ir with δ̇(0) = 0
pitch = -e.path_angle + np.arctan(alpha0)
y0 = [u0, 0.0, u0 * alpha0, 2.0, omega0.real, omega0.imag]
y0 += [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0, e.altitude]
six = solve_ivp(
    body_axis_6dof, (0, DURATION), y0, t_eval=ts, args=(raw,), method="DOP853",
    rtol=1e-10, atol=1e-12,
)  # fmt: skip
p_6 = six.y[3]
aoa_6 = np.hypot(six.y[1], six.y[2]) / six.y[0]
print(
    f"reentry vs 6-DOF: max |Δp|/p = {np.max(np.abs(p_num - p_6) / p_6):.2e} "
    f"(α_T ≤ {np.degrees(aoa_6.max()):.2f}°); multiple scales vs 6-DOF: "
    f"{np.max(np.abs(p_ms - p_6) / p_6):.2e}"
)

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
axes[0].plot(ts, p_6, lw=2.5, color="0.75", label="body-axis 6-DOF")
axes[0].plot(ts, p_num, lw=1.0, label="reentry model (eqs. 1–3)")
axes[0].plot(ts, p_ms, "--", lw=1.0, label="multiple scales (9)–(10)")
axes[0].set(xlabel="time (s)", ylabel="roll rate p (rad/s)", title="Fig. 1 case")
axes[0].legend()
axes[1].semilogy(ts, np.abs(p_num - p_ms), lw=0.8, label="|p − (p₀ + p₁)|")
axes[1].semilogy(ts, np.abs(p_num - np.asarray(ms.slow_roll_rate)), lw=0.8, label="|p − p₀|")
axes[1].semilogy(ts, np.abs(p_num - p_6), lw=0.8, label="|p − p_6DOF|")
axes[1].set(xlabel="time (s)", ylabel="rad/s", title="differences")
axes[1].legend()
for ax in axes:
    ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(FIGDIR / "reentry_roll_rate.png", dpi=110)

# %% [markdown]
# ## Angle-of-attack envelope (21)
# The envelope |F| + a₁ + a₂ of the first-order solution against the integrated |δ|:
# the yaw converges through the damping λ and grows like (u₀ω)^{−1/2} as the vehicle
# slows.

# %%
aoa_num = np.degrees(np.abs(np.asarray(sol.xi)))
env = np.degrees(np.asarray(ms.envelope))
# The integrated envelope: the largest |δ| within ±0.15 s (one to two yaw cycles).
w = 30
env_num = np.array([aoa_num[max(i - w, 0) : i + w + 1].max() for i in range(len(ts))])
osc = np.degrees(np.sum(np.asarray(ms.amplitudes), axis=1))  # a₁ + a₂, deg
aoa_ms = np.degrees(np.abs(np.asarray(ms.xi)))
env_ms = np.array([aoa_ms[max(i - w, 0) : i + w + 1].max() for i in range(len(ts))])
yawing = osc > 0.2 * osc[0]
rel = (env_num - env_ms)[yawing] / osc[yawing]
dxi = np.degrees(np.abs(np.asarray(sol.xi) - np.asarray(ms.xi)))
print(
    f"envelope (21) {env[0]:.3f}° → {env[-1]:.4f}°; windowed maximum of |δ| minus that of the "
    f"first-order δ, relative to a₁ + a₂, while a₁ + a₂ > 20 % of its start: "
    f"{rel.min():+.3f} … {rel.max():+.3f}; max |δ − δ_MS| = {dxi.max():.2e}° "
    f"({dxi.max() / osc[0]:.1e} of a₁ + a₂ at the start)"
)
fig, ax = plt.subplots(figsize=(8, 4.2))
ax.plot(ts, aoa_num, lw=0.4, label="reentry model |δ|")
ax.plot(ts, env_num, lw=1.0, label="integrated envelope (±0.15 s maximum)")
ax.plot(ts, env, "k--", lw=1.0, label="(21): |F| + a₁ + a₂")
ax.plot(ts, np.degrees(np.abs(np.asarray(ms.trim_response))), ":", label="|F| (trim response)")
ax.set(xlabel="time (s)", ylabel="total angle of attack (deg)", yscale="log")
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(FIGDIR / "reentry_envelope.png", dpi=110)

# %% [markdown]
# ## Monte Carlo: roll lock-in over c, α_t and p₀
# Draws: c ~ U(0, 0.3 in), α_t ~ U(0, 1°), p₀ ~ U(0, 10 rad/s), the rest as in Fig. 1,
# starting at the trim. **Lock-in criterion:** the roll rate stays within ±10 % of the
# resonance (|p/ω₁ − 1| ≤ 0.1, ω₁ the fast mode's frequency in non-rolling axes, which is
# p_c at resonance) for at least 2 s of the entry, or the yaw diverges (|δ| > 1 rad)
# after the roll reached the resonance. The first-order theory's verdict: its slow flow
# reaches k = p₀/p_c → 1 within the entry (`resonance_time` finite).

# %%
N_MC = 16 if QUICK else 256
BATCH = 16 if QUICK else 64
rng = np.random.default_rng(2024)
draw_c = rng.uniform(0.0, 0.3 * 0.0254, N_MC)
draw_at = rng.uniform(0.0, np.radians(1.0), N_MC)
draw_p0 = rng.uniform(0.0, 10.0, N_MC)
ts_mc = np.linspace(0.0, DURATION, 471)
dt_mc = ts_mc[1] - ts_mc[0]


def one_entry(c, at, p0):
    config = eqx.tree_at(lambda k: (k.cg_offset, k.aero.trim), cfg, (c, (0.0, at)))
    initial = jf.ReentryInitialState(roll_rate=p0)
    s = jf.simulate(jf.Reentry(), config, initial, duration=DURATION, ts=ts_mc, max_steps=400_000)
    near = (jnp.abs(s.p_over_omega1 - 1.0) <= 0.1) & s.valid
    reached = jnp.max(jnp.where(s.valid, s.p_over_omega1, 0.0)) >= 0.9
    locked = (jnp.sum(near) * dt_mc >= 2.0) | (reached & (s.result == jf.RESULTS.code("diverged")))
    m = reentry_multiple_scales(config, initial, ts_mc)
    return locked, reached, jnp.isfinite(m.resonance_time), jnp.max(s.roll_rate)


batched = eqx.filter_jit(eqx.filter_vmap(one_entry))
out = [
    batched(*(jnp.asarray(x[i : i + BATCH]) for x in (draw_c, draw_at, draw_p0)))
    for i in range(0, N_MC, BATCH)
]
locked, reached, ms_res, p_max = (np.concatenate([np.asarray(o[j]) for o in out]) for j in range(4))
n_lock = int(locked.sum())
prob = n_lock / N_MC
half = 1.96 * np.sqrt(max(prob * (1 - prob), 1e-12) / N_MC)
print(
    f"{N_MC} entries: lock-in in {n_lock} (P = {prob:.2f} ± {half:.2f}, 95 %); resonance "
    f"reached in {int(reached.sum())}; first-order theory reaches k → 1 in "
    f"{int(ms_res.sum())} (agrees with 'reached' in {int((ms_res == reached).sum())})"
)

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
prod = draw_c / 0.0254 * np.degrees(draw_at)
for ax, x, lab in ((axes[0], prod, "c·α_t (in·deg)"), (axes[1], draw_p0, "p₀ (rad/s)")):
    ax.scatter(x[~locked], p_max[~locked], s=12, label="no lock-in")
    ax.scatter(x[locked], p_max[locked], s=12, color="C3", label="lock-in")
    ax.set(xlabel=lab, ylabel="max roll rate (rad/s)")
    ax.grid(alpha=0.3)
axes[0].legend()
fig.suptitle(f"roll lock-in: {n_lock}/{N_MC} entries")
fig.tight_layout()
fig.savefig(FIGDIR / "reentry_lock_in.png", dpi=110)
