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
# # Trajectories: the 105 mm shell from muzzle to impact
#
# McCoy's 105 mm HE M1 (*Modern Exterior Ballistics*, Ex. 9.2) flown as a point mass and
# as a 6-DOF rigid body: trajectories, yaw histories, a firing table, the elevation that
# hits a given range, and the yaw of repose of linear theory
# (`yaw-of-repose-ballistic-match.md` eqs. 5, 7–9) against the 6-DOF's own
# cycle-averaged yaw along the trajectory, with the drift estimate of eq. 17.
# `docs/trajectories.md` describes the commands. `JAXFLIGHT_QUICK=1` flies fewer shots;
# figures go to `$JAXFLIGHT_FIGDIR`.

# %%
import dataclasses
import os
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxflight as jf  # noqa: E402

# One convention in every notebook: JAXFLIGHT_QUICK=1 (any value but "" and "0") is quick
# mode; figures go to $JAXFLIGHT_FIGDIR, default the `figures/` folder beside the notebook.
HERE = pathlib.Path(__file__).parent if "__file__" in globals() else pathlib.Path.cwd()
QUICK = os.environ.get("JAXFLIGHT_QUICK", "0") not in ("", "0")
FIGDIR = pathlib.Path(os.environ.get("JAXFLIGHT_FIGDIR", HERE / "figures"))
FIGDIR.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## A firing table of the point mass
# All elevations in one batched run (`jf.firing_table`, elevations in rad).

# %%
pm = jf.load_case("point_mass_105mm")
mil = np.arange(100.0, 1500.0, 100.0 if QUICK else 25.0)
table = jf.firing_table(pm, mil * 2 * np.pi / 6400)
rows = table.rows()
assert (rows["result"] == jf.RESULTS.code("successful")).all()
for i in range(0, len(mil), max(1, len(mil) // 8)):
    print(
        f"QE {rows['elevation_mil'][i]:6.0f} mil: range {rows['range'][i]:8.1f} m, "
        f"time of flight {rows['time_of_flight'][i]:5.1f} s, summit {rows['max_height'][i]:7.1f} m"
    )
best = int(np.argmax(rows["range"]))
print(
    f"largest range of the table {rows['range'][best]:.0f} m at {rows['elevation_mil'][best]:.0f} mil"
)

# %% [markdown]
# ## Aiming: the elevation that hits 9 km
# Newton's method on the exact derivative ∂range/∂elevation (forward mode through the
# integration and the impact event), both branches.

# %%
low = jf.aim(pm, 9000.0)
high = jf.aim(pm, 9000.0, high_angle=True)
print(f"low angle  {low.elevation_mil:8.3f} mil, {low.iterations} Newton iterations")
print(f"high angle {high.elevation_mil:8.3f} mil, {high.iterations} Newton iterations")
assert abs(low.range - 9000.0) < 0.05 and abs(high.range - 9000.0) < 0.05
assert low.elevation < rows["elevation"][best] < high.elevation

# %% [markdown]
# ## The 6-DOF shell: charge 1 at 45°
# McCoy's charge 1 (205 m/s, 1/18 twist, 1.44 rad/s muzzle yaw rate). The yaw history
# shows the epicyclic motion damping onto the yaw of repose, which grows towards the summit
# as the shell slows and the path turns fastest.

# %%
m1 = jf.load_case("m1_105mm")
shot = jf.SixDofLaunch(
    muzzle_velocity=205.0, elevation=np.radians(45.0), twist=18.0, yaw_rate=(0.0, 1.44)
)
sol = jf.simulate(
    m1.model(), m1.config, shot, duration=40.0, save_every=0.005, rtol=1e-8, atol=1e-8
)
print(
    f"range {float(sol.range):.0f} m (McCoy 3760), time of flight "
    f"{float(sol.time_of_flight):.2f} s (28.5), drift {float(sol.drift):.1f} m right"
)
t = jf.trajectory_table(sol)
fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
ax[0].plot(t["x"], t["y"])
ax[0].set(xlabel="range (m)", ylabel="height (m)", title="trajectory")
ax[1].plot(t["x"], t["z"])
ax[1].set(xlabel="range (m)", ylabel="drift (m, right)", title="drift")
ax[2].plot(t["time"], np.degrees(t["total_aoa"]), lw=0.5)
ax[2].set(xlabel="time (s)", ylabel="total angle of attack (deg)", title="yaw")
fig.tight_layout()
fig.savefig(FIGDIR / "trajectories_six_dof.png", dpi=110)

# %% [markdown]
# ## Yaw of repose: linear theory against the 6-DOF
# `jf.repose_along_trajectory` evaluates K₄ (eq. 5) and the approximations (eqs. 7–9) at
# the local flight condition of every save point, and averages the 6-DOF yaw over one
# fast and one slow epicyclic period.

# %%
rep = jf.repose_along_trajectory(m1.config, sol)
err = rep.relative_error("k4")
ok = np.isfinite(err) & (np.asarray(rep.sg) > 1.5) & (np.asarray(rep.time) > 5.0)
print(
    f"K4 against the 6-DOF mean yaw (t > 5 s): median {np.median(err[ok]):.3f}, max {err[ok].max():.3f}"
)
assert np.median(err[ok]) < 0.05
fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
tt = np.asarray(rep.time)
ax[0].plot(tt, np.degrees(np.asarray(sol.yaw)[:, 0]), lw=0.3, color="0.7", label="6-DOF yaw")
ax[0].plot(tt, np.degrees(np.asarray(rep.mean_right)), label="6-DOF cycle mean")
ax[0].plot(tt, np.degrees(np.asarray(rep.k4_right)), "--", label="K₄ (eq. 5)")
ax[0].plot(tt, np.degrees(np.asarray(rep.approx_right)), ":", label="eq. 8")
ax[0].set(xlabel="time (s)", ylabel="yaw to the right (deg)", xlim=(0, float(sol.time_of_flight)))
ax[0].legend()
ax[1].plot(tt, np.asarray(rep.sg))
ax[1].set(xlabel="time (s)", ylabel="s_g", xlim=(0, float(sol.time_of_flight)))
fig.tight_layout()
fig.savefig(FIGDIR / "trajectories_repose.png", dpi=110)

# %% [markdown]
# ## Drift: eq. 17 against the 6-DOF
# Eq. 17 assumes a vacuum trajectory and a constant yaw of repose; on this drag-slowed
# path it underestimates the drift. Its use is the sensitivity 𝔇 = C I_x (eq. 18).

# %%
d = jf.drift_estimate(m1.config, sol, np.radians(45.0))
print(
    f"eq. 17: {d['eq17']:.1f} m, 6-DOF: {d['six_dof']:.1f} m "
    f"(relative error {d['relative_error']:+.2f})"
)
assert d["eq17"] > 0 and d["six_dof"] > 0

# %% [markdown]
# ## A 6-DOF firing table, right- and left-hand twist
# The same batched call on the 6-DOF case; the left-hand twist is the case's launch with
# `twist` negated: it drifts left by the same amount.

# %%
qe = np.radians([30.0, 50.0] if QUICK else [20.0, 30.0, 40.0, 50.0, 60.0])
right = jf.firing_table(m1, qe)
left_case = dataclasses.replace(m1, initial=eqx.tree_at(lambda s: s.twist, m1.initial, -18.0))
left = jf.firing_table(left_case, qe)
for i in range(len(qe)):
    print(
        f"QE {np.degrees(qe[i]):4.0f} deg: range {float(right.range[i]):8.1f} m, drift "
        f"{float(right.drift[i]):+6.1f} m (left-hand {float(left.drift[i]):+6.1f} m)"
    )
assert (np.asarray(right.drift) > 0).all() and (np.asarray(left.drift) < 0).all()
