"""Benchmark *trajectory-mc*: dispersed 6-DOF shots of the 105 mm M1 shell to impact.

Case `m1_105mm` (McCoy, *Modern Exterior Ballistics*, Example 9.2, flown with the `six_dof`
model) at a high quadrant elevation (70°, charge 7, McCoy's 3.64 rad/s muzzle yaw rate for
that run), with dispersed muzzle velocity, elevation, crosswind, C_D (a factor on the C_D0
table) and C_Mα (a factor on the C_Mα0 table), integrated to ground impact.

Rows (one process, one run):

- `jaxflight`: `eqx.filter_jit(eqx.filter_vmap(jf.simulate))` over the shots, the solver
  and tolerance of `--solver`/`--rtol` (default Dopri8 at rtol = atol = 1e-8; the case's
  own setting is Tsit5 at 1e-8), timed warm (compilation reported separately);
- `jaxflight_tsit5` (on `--baseline-shots`, default 64): the same at the case's Tsit5,
  rtol = atol = 1e-8 (the configuration before the solver choice), for the side-by-side
  ratio;
- `numba_soa`: the same method written for speed (`_sixdof_soa.py`): the same equations
  from the same case values and initial states, the same tableau (diffrax's, as arrays),
  the same step-size controller (diffrax's PID defaults) and the same ground-impact stop;
  lane groups of 8 samples side by side, sample loop innermost, fast-math without the
  finite-math flags, `prange` over 2 threads; its impact points are compared with
  jaxflight's per sample;
- `scipy_solve_ivp_loop`: `scipy.integrate.solve_ivp` (DOP853, rtol = atol = 1e-8) in a
  Python loop, right-hand side written here in numpy from the raw case file (McCoy's
  axis-vector equations, ISA 1976 troposphere, bilinear tables), ground event; timed on a
  subset and extrapolated;
- accuracy of each row's range, drift and time of flight against `solve_ivp` at rtol
  1e-11 (same numpy right-hand side) on that subset, and against jaxflight's own Dopri8
  at rtol 1e-12 (same equations as the rows; the numpy right-hand side uses the
  reference ISA constants of `tests/reference_flight.py`, which differ slightly);
- firing table: `jaxflight.firing_table` of 100 elevations (45°–75°) at the row's solver
  settings, warm.

Run: `python benchmarks/trajectory_mc.py [--quick]` (quick: 64 shots, 2 reference shots,
10 firing-table elevations). Writes `benchmarks/results/trajectory_mc_<date>[_quick].{md,json}`.
The numba kernel takes minutes to compile on a loaded 2-core machine (14 min at load 13);
it is cached (`benchmarks/__pycache__`).
"""

import argparse
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import time
import tomllib

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

import jaxflight as jf  # noqa: E402
from jaxflight._threads import default_threads  # noqa: E402
from tests.reference_flight import CASES as CASE_DIR, isa  # noqa: E402

ELEVATION = math.radians(70.0)
YAW_RATE = 3.64  # rad/s, McCoy Table 9.4, charge 7 at 70°
DURATION = 150.0
G = 9.80665


def draw(n, seed):
    """Dispersions: V₀ σ 2 m/s, elevation σ 1 mil, crosswind σ 3 m/s, C_D and C_Mα factors
    σ 2 % and 3 %."""
    rng = np.random.default_rng(seed)
    return dict(
        v0=493.0 + 2.0 * rng.standard_normal(n),
        elevation=ELEVATION + (2 * np.pi / 6400) * rng.standard_normal(n),
        wind_z=3.0 * rng.standard_normal(n),
        cd_factor=1.0 + 0.02 * rng.standard_normal(n),
        cma_factor=1.0 + 0.03 * rng.standard_normal(n),
    )


# --------------------------------------------------------------------------------------
# numpy right-hand side from the raw case file
# --------------------------------------------------------------------------------------
class RawShell:
    """The raw case values and McCoy's 6-DOF equations in numpy (one shot)."""

    def __init__(self):
        data = tomllib.loads((CASE_DIR / "m1_105mm.toml").read_text())
        v, a, lau = data["vehicle"], data["aero"], data["launch"]
        self.d, self.m, self.ix, self.iy = v["diameter"], v["mass"], v["Ix"], v["Iy"]
        self.twist = lau["twist"]
        self.tables = {k: t for k, t in a.items() if isinstance(t, dict)}

    def coef(self, name, mach, aoa, factor=1.0):
        t = self.tables.get(name)
        if t is None:
            return 0.0
        if "aoa" not in t:
            return factor * float(np.interp(mach, t["mach"], t["values"]))
        ms, aa, vals = np.asarray(t["mach"]), np.asarray(t["aoa"]), np.asarray(t["values"])
        i = min(max(np.searchsorted(ms, mach, side="right") - 1, 0), len(ms) - 2)
        j = min(max(np.searchsorted(aa, aoa, side="right") - 1, 0), len(aa) - 2)
        u = min(max((mach - ms[i]) / (ms[i + 1] - ms[i]), 0.0), 1.0)
        w = min(max((aoa - aa[j]) / (aa[j + 1] - aa[j]), 0.0), 1.0)
        lo = (1 - w) * vals[i, j] + w * vals[i, j + 1]
        hi = (1 - w) * vals[i + 1, j] + w * vals[i + 1, j + 1]
        return factor * ((1 - u) * lo + u * hi)

    def rhs(self, wind, kcd, kcma):
        d, m, ix, iy = self.d, self.m, self.ix, self.iy
        wind = np.asarray(wind, float)
        area = math.pi * d * d / 4

        def f(t, y):
            u, axis, h = y[3:6], y[6:9], y[9:12]
            x = axis / math.sqrt(axis @ axis)
            rho, sound = isa(y[1])
            v = u - wind
            v2 = v @ v
            vs = math.sqrt(v2)
            va = v @ x
            vx = np.cross(v, x)
            sin2 = (vx @ vx) / v2
            aoa = 0.0 if sin2 < 1e-20 else math.asin(math.sqrt(sin2))
            mach = vs / sound
            cd0 = self.coef("CD", mach, aoa, kcd)
            cd = cd0 + self.coef("CD2", mach, aoa) * sin2
            cla = self.coef("CLa", mach, aoa) + self.coef("CLa2", mach, aoa) * sin2
            cma = self.coef("Cma", mach, aoa, kcma) + self.coef("Cma2", mach, aoa) * sin2
            hx = h @ x
            spin = iy / ix * hx
            q = 0.5 * rho * area
            force = q * (
                -cd * vs * v
                + cla * (v2 * x - va * v)
                + d * self.coef("CNpa", mach, aoa) * spin * vx
            )
            acc = force / m
            acc[1] -= G
            mom = (
                q
                * d
                * (
                    vs * cma * vx
                    + d * vs * self.coef("Cmq", mach, aoa) * (h - hx * x)
                    + d * self.coef("Cmpa", mach, aoa) * spin * (v - va * x)
                    + d * vs * self.coef("Clp", mach, aoa) * spin * x
                )
            )
            return np.concatenate([u, acc, np.cross(h, x), mom / iy, [spin]])

        return f

    def y0(self, v0, elevation):
        e_u = np.array([math.cos(elevation), math.sin(elevation), 0.0])
        e_right = np.array([0.0, 0.0, 1.0])
        e_up = np.cross(e_right, e_u)
        rate = YAW_RATE * e_up
        rate = rate - (rate @ e_u) * e_u
        p0 = 2 * math.pi * v0 / (self.twist * self.d)
        h = np.cross(e_u, rate) + self.ix / self.iy * p0 * e_u
        return np.concatenate([np.zeros(3), v0 * e_u, e_u, h, [0.0]])

    def shot(self, s, i, rtol, atol):
        """`(range, drift, time of flight, steps)` of shot `i` of the draws `s`."""
        f = self.rhs([0.0, 0.0, s["wind_z"][i]], s["cd_factor"][i], s["cma_factor"][i])

        def ground(t, y):
            return y[1]

        ground.terminal, ground.direction = True, -1
        sol = solve_ivp(
            f,
            (0.0, DURATION),
            self.y0(s["v0"][i], s["elevation"][i]),
            method="DOP853",
            rtol=rtol,
            atol=atol,
            events=ground,
            first_step=1e-4,
        )
        ye, te = sol.y_events[0], sol.t_events[0]
        assert len(te) == 1, sol.message
        return float(ye[0][0]), float(ye[0][2]), float(te[0]), int(sol.nfev)


# --------------------------------------------------------------------------------------
# jaxflight
# --------------------------------------------------------------------------------------
SOLVERS = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}


def shot_inputs(config0, launch0, v0, elevation, wind_z, kcd, kcma):
    """The configuration and launch of one dispersed shot (C_D0, C_Mα0 tables scaled)."""
    aero = config0.aero
    aero = eqx.tree_at(
        lambda a: (a.CD.values, a.Cma.values),
        aero,
        (kcd * aero.CD.values, kcma * aero.Cma.values),
    )
    config = eqx.tree_at(lambda c: (c.aero, c.wind), config0, (aero, jnp.stack([0.0, 0.0, wind_z])))
    launch = eqx.tree_at(lambda la: (la.muzzle_velocity, la.elevation), launch0, (v0, elevation))
    return config, launch


def jaxflight_batch(case, solver="dopri8", rtol=1e-8, atol=1e-8, max_steps=8192, group=128):
    model = jf.MODELS["six_dof"]()
    config0, launch0 = case.config, case.initial
    launch0 = eqx.tree_at(lambda la: la.yaw_rate, launch0, (0.0, YAW_RATE))

    def one(*shot):
        config, launch = shot_inputs(config0, launch0, *shot)
        sol = jf.simulate(
            model,
            config,
            launch,
            duration=DURATION,
            ts=jnp.array([0.0, DURATION]),
            solver=SOLVERS[solver](),
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
        )
        return sol.range, sol.drift, sol.time_of_flight, sol.result, sol.stats["num_steps"]

    @eqx.filter_jit
    def batch(*a):
        # Groups of `group` shots vmapped one after another: the 6-DOF's dense output keeps
        # a buffer of `max_steps` steps of solver state per shot (Dopri8: 2 KB a step).
        n = a[0].shape[0]
        g = min(group, n)
        pad = -n % g
        a = [jnp.concatenate([x, jnp.repeat(x[:1], pad)]).reshape(-1, g) for x in a]
        out = jax.lax.map(lambda xs: jax.vmap(one)(*xs), tuple(a))
        return tuple(x.reshape(-1)[:n] for x in out)

    return batch


def initial_states(case, s):
    """jaxflight's initial states `(16, n)` of the draws (the numba row starts from them)."""
    model = jf.MODELS["six_dof"]()
    launch0 = eqx.tree_at(lambda la: la.yaw_rate, case.initial, (0.0, YAW_RATE))
    p = model.parameters(case.config)

    def y0(v0, e):
        la = eqx.tree_at(lambda la: (la.muzzle_velocity, la.elevation), launch0, (v0, e))
        return model.init(p, la)

    ys = jax.vmap(y0)(jnp.asarray(s["v0"]), jnp.asarray(s["elevation"]))
    return np.ascontiguousarray(np.asarray(ys).T)


def numba_soa(case, s, solver, rtol, atol, lanes=8):
    """`run()` of the SoA numba kernel on the draws `s` and its inputs."""
    import _sixdof_soa as nb

    data = tomllib.loads((CASE_DIR / "m1_105mm.toml").read_text())
    v = data["vehicle"]
    n = len(s["v0"])
    pad = -n % lanes
    y0 = initial_states(case, s)
    y0 = np.concatenate([y0, np.repeat(y0[:, :1], pad, axis=1)], axis=1)

    def col(k):
        return np.ascontiguousarray(np.concatenate([s[k], np.repeat(s[k][:1], pad)]))

    wz, kcd, kcma = col("wind_z"), col("cd_factor"), col("cma_factor")
    params = np.array([v["diameter"], v["mass"], v["Ix"], v["Iy"], G, 0.0])
    tables = nb.pack_tables(data["aero"])
    atm = nb.atmosphere_array()
    tab = nb.tableau_arrays(SOLVERS[solver]())
    sin2 = math.sin(1.0) ** 2  # the case's aoa_limit = 1 rad

    def run():
        out = np.zeros((6, n + pad))
        nb.kernel(
            y0, wz, kcd, kcma, params, *tables, atm, *tab, rtol, atol, DURATION, 200_000,
            sin2, lanes, out,
        )  # fmt: skip
        return out[:, :n]

    return run


def engine_inputs(case, s, n):
    """Per-shot parameters and initial states of the first `n` draws for
    `jaxflight.run_model_chunk` (the contract engine `jaxflight mc` runs)."""
    model = jf.MODELS["six_dof"]()
    config0 = case.config
    launch0 = eqx.tree_at(lambda la: la.yaw_rate, case.initial, (0.0, YAW_RATE))

    def one(*shot):
        config, launch = shot_inputs(config0, launch0, *shot)
        p = model.parameters(config)
        return p, model.init(p, launch)

    keys = ("v0", "elevation", "wind_z", "cd_factor", "cma_factor")
    return model, jax.vmap(one)(*(jnp.asarray(s[k][:n]) for k in keys))


def engine_row(model, params, y0, solver, tol, backend):
    """`run_model_chunk` first call (compilation or kernel build included) and warm."""
    settings = jf.EnsembleSettings(
        duration=DURATION, solver=solver, rtol=tol, atol=tol, backend=backend
    )
    _, first = timed(lambda: jf.run_model_chunk(model, params, y0, settings))
    out, warm = timed(lambda: jf.run_model_chunk(model, params, y0, settings))
    return out, first, warm


def timed(f, *a):
    t = time.perf_counter()
    out = jax.block_until_ready(f(*a))
    return out, time.perf_counter() - t


def main():
    import numba

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="64 shots, 2 reference shots")
    ap.add_argument("--shots", type=int, default=None, help="jaxflight shots (10,000; quick 64)")
    ap.add_argument("--subset", type=int, default=None, help="scipy/reference shots (8; quick 2)")
    ap.add_argument(
        "--table", type=int, default=None, help="firing-table elevations (100; quick 10)"
    )
    ap.add_argument("--solver", default="dopri8", choices=sorted(SOLVERS))
    ap.add_argument("--rtol", type=float, default=1e-8, help="rtol = atol of the rows")
    ap.add_argument("--baseline-shots", type=int, default=64, help="shots of jaxflight_tsit5")
    ap.add_argument("--numba-shots", type=int, default=None, help="numba shots (all)")
    ap.add_argument(
        "--engine-shots", type=int, default=None, help="run_model_chunk shots (256; quick 64)"
    )
    ap.add_argument("--threads", type=int, default=2, help="numba threads")
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    args = ap.parse_args()
    q = args.quick
    n = args.shots or (64 if q else 10_000)
    n_sub = args.subset or (2 if q else 8)
    n_tab = args.table or (10 if q else 100)
    n_nb = min(args.numba_shots or n, n)
    n_base = min(args.baseline_shots, n)
    tol = args.rtol
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    t0 = time.time()
    rec = dict(
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        jax=jax.__version__,
        numba=numba.__version__,
        threads=numba.get_num_threads(),
        load_before=open("/proc/loadavg").read().split()[:3],
        quick=q,
        shots=n,
        subset=n_sub,
        elevation_deg=math.degrees(ELEVATION),
        solver=args.solver,
        rtol=tol,
    )
    case = jf.load_case("m1_105mm")
    s = draw(n, seed=5)
    keys = ("v0", "elevation", "wind_z", "cd_factor", "cma_factor")
    args_j = tuple(jnp.asarray(s[k]) for k in keys)

    # jaxflight, chosen solver: first call (compile + run), then warm.
    batch = jaxflight_batch(case, args.solver, tol, tol)
    _, first = timed(batch, *args_j)
    out, warm = timed(batch, *args_j)
    rng_, drift, tof, res, steps = (np.asarray(x) for x in out)
    rec["jaxflight"] = dict(
        method=f"jit(vmap(simulate)), {args.solver}, rtol {tol:g}, atol {tol:g}",
        first_call_s=first,
        warm_s=warm,
        compile_s=max(first - warm, 0.0),
        shots_per_s=n / warm,
        failed=int(np.sum(res != 0)),
        mean_steps=float(np.mean(steps)),
        range_mean=float(np.mean(rng_)),
        range_std=float(np.std(rng_)),
        drift_mean=float(np.mean(drift)),
        drift_std=float(np.std(drift)),
    )
    # The contract engine (`jaxflight mc`): diffrax on XLA (default) and the lockstep C
    # kernel (backend "compiled"), on the first `--engine-shots` shots.
    n_eng = min(args.engine_shots or (64 if q else 256), n)
    model, (p_e, y_e) = engine_inputs(case, s, n_eng)
    for name, backend in (("engine_xla", "auto"), ("engine_compiled", "compiled")):
        o, first_e, warm_e = engine_row(model, p_e, y_e, args.solver, tol, backend)
        rec[name] = dict(
            method=f"run_model_chunk, backend {backend!r}, {args.solver}, rtol {tol:g}; "
            f"{n_eng} shots, {default_threads()} threads",
            first_call_s=first_e,
            warm_s=warm_e,
            shots_per_s=n_eng / warm_e,
            failed=int(np.sum(np.asarray(o.result) != 0)),
            vs_jaxflight_max_abs_range_m=float(
                np.max(np.abs(np.asarray(o.summaries["range"]) - rng_[:n_eng]))
            ),
            vs_jaxflight_max_abs_drift_m=float(
                np.max(np.abs(np.asarray(o.summaries["drift"]) - drift[:n_eng]))
            ),
        )
    # numba SoA: the same method (first call compiles or loads the cache).
    s_nb = {k: v[:n_nb] for k, v in s.items()}
    run_nb = numba_soa(case, s_nb, args.solver, tol, tol)
    t = time.perf_counter()
    run_nb()
    nb_first = time.perf_counter() - t
    t = time.perf_counter()
    o_nb = run_nb()
    nb_warm = time.perf_counter() - t
    rec["numba_soa"] = dict(
        method=f"SoA lanes of 8, {args.solver} + PID rtol {tol:g}, fastmath, prange "
        f"{rec['threads']} threads; {n_nb} shots",
        first_call_s=nb_first,
        warm_s=nb_warm,
        shots_per_s=n_nb / nb_warm,
        mean_steps=float(np.mean(o_nb[3])),
        failed=int(np.sum(o_nb[5] != 0)),
        vs_jaxflight_max_abs_range_m=float(np.max(np.abs(o_nb[0] - rng_[:n_nb]))),
        vs_jaxflight_max_abs_drift_m=float(np.max(np.abs(o_nb[1] - drift[:n_nb]))),
        vs_jaxflight_max_abs_tof_s=float(np.max(np.abs(o_nb[2] - tof[:n_nb]))),
        vs_jaxflight_max_abs_steps=int(np.max(np.abs(o_nb[3] - steps[:n_nb]))),
    )
    # jaxflight at the case's Tsit5 1e-8 (the configuration before), on a subset.
    base = jaxflight_batch(case, "tsit5", case.run.rtol, case.run.atol, max_steps=16_384)
    args_b = tuple(a[:n_base] for a in args_j)
    _, b_first = timed(base, *args_b)
    out_b, b_warm = timed(base, *args_b)
    rec["jaxflight_tsit5"] = dict(
        method=f"jit(vmap(simulate)), tsit5, rtol {case.run.rtol:g}, atol {case.run.atol:g}; "
        f"{n_base} shots",
        compile_s=max(b_first - b_warm, 0.0),
        warm_s=b_warm,
        shots_per_s=n_base / b_warm,
        mean_steps=float(np.mean(np.asarray(out_b[4]))),
    )
    # Reference: jaxflight's Dopri8 at rtol 1e-12 on the subset (same equations).
    ref_j = jaxflight_batch(case, "dopri8", 1e-12, 1e-12, max_steps=65_536, group=8)
    out_r = [np.asarray(x) for x in ref_j(*(a[:n_sub] for a in args_j))]

    raw = RawShell()
    t = time.perf_counter()
    sc = [raw.shot(s, i, 1e-8, 1e-8) for i in range(n_sub)]
    dt_sc = (time.perf_counter() - t) / n_sub
    ref = [raw.shot(s, i, 1e-11, 1e-11) for i in range(n_sub)]
    rows_ref_j = [(out_r[0][i], out_r[1][i], out_r[2][i]) for i in range(n_sub)]

    def acc(rows, against):
        return {
            k: float(max(abs(rows[i][j] - against[i][j]) for i in range(n_sub)))
            for j, k in enumerate(
                ("max_abs_err_range_m", "max_abs_err_drift_m", "max_abs_err_tof_s")
            )
        }

    rec["scipy_solve_ivp_loop"] = dict(
        method="DOP853, rtol 1e-8, atol 1e-8, numpy RHS; timed on the subset, extrapolated",
        s_per_shot=dt_sc,
        shots_per_s=1 / dt_sc,
        mean_rhs_evaluations=float(np.mean([r[3] for r in sc])),
        accuracy=acc(sc, ref),
    )
    jrows = [(rng_[i], drift[i], tof[i]) for i in range(n_sub)]
    rec["jaxflight"]["accuracy"] = acc(jrows, ref)
    rec["jaxflight"]["accuracy_vs_own_reference"] = acc(jrows, rows_ref_j)
    brows = [tuple(np.asarray(out_b[j])[i] for j in range(3)) for i in range(min(n_sub, n_base))]
    if len(brows) == n_sub:
        rec["jaxflight_tsit5"]["accuracy"] = acc(brows, ref)
        rec["jaxflight_tsit5"]["accuracy_vs_own_reference"] = acc(brows, rows_ref_j)
    if n_nb >= n_sub:
        nrows = [tuple(o_nb[j][i] for j in range(3)) for i in range(n_sub)]
        rec["numba_soa"]["accuracy"] = acc(nrows, ref)
        rec["numba_soa"]["accuracy_vs_own_reference"] = acc(nrows, rows_ref_j)
    rec["scipy_solve_ivp_loop"]["accuracy_vs_own_reference"] = acc(sc, rows_ref_j)
    j = rec["jaxflight"]
    rec["jaxflight_over_scipy"] = j["shots_per_s"] / rec["scipy_solve_ivp_loop"]["shots_per_s"]
    rec["jaxflight_over_numba_soa"] = j["shots_per_s"] / rec["numba_soa"]["shots_per_s"]
    rec["jaxflight_over_jaxflight_tsit5"] = j["shots_per_s"] / rec["jaxflight_tsit5"]["shots_per_s"]
    rec["jaxflight_10000_shots_estimate_s"] = j["compile_s"] + 10_000 / j["shots_per_s"]

    # Firing table: `jaxflight.firing_table` of n_tab elevations, nominal shell, warm.
    els = np.radians(np.linspace(45.0, 75.0, n_tab))
    launch = eqx.tree_at(lambda la: la.yaw_rate, case.initial, (0.0, YAW_RATE))
    case_ft = dataclasses.replace(case, initial=launch)
    settings = dict(solver=args.solver, rtol=tol, atol=tol, max_steps=8192)
    _, ft_first = timed(lambda: jf.firing_table(case_ft, els, **settings).range)
    ft, ft_warm = timed(lambda: jf.firing_table(case_ft, els, **settings))
    rec["firing_table"] = dict(
        elevations=n_tab,
        settings=settings,
        first_call_s=ft_first,
        warm_s=ft_warm,
        range_m=[float(x) for x in np.asarray(ft.range)],
        max_height_m=[float(x) for x in np.asarray(ft.max_height)],
    )
    rec["load_after"] = open("/proc/loadavg").read().split()[:3]
    rec["total_s"] = time.time() - t0
    write(rec, args.out)


def write(rec, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    stem = f"trajectory_mc_{rec['date'][:10]}{'_quick' if rec['quick'] else ''}"
    with open(os.path.join(out_dir, stem + ".json"), "w") as f:
        json.dump(rec, f, indent=2)
    j, nb = rec["jaxflight"], rec["numba_soa"]
    lines = [
        f"# trajectory-mc benchmark ({rec['date']})",
        "",
        f"Machine: {rec['machine']}; load average before {rec['load_before']}, after "
        f"{rec['load_after']}. jax {rec['jax']}, numba {rec['numba']} ({rec['threads']} "
        f"threads). m1_105mm at {rec['elevation_deg']:.0f}°, {rec['shots']} dispersed shots; "
        f"accuracy on {rec['subset']} shots against solve_ivp DOP853 rtol 1e-11 (numpy RHS) "
        "and, in brackets, against jaxflight Dopri8 rtol 1e-12 (same equations).",
        "",
        "| row | shots/s | mean steps | max abs Δ range (m) | max abs Δ drift (m) | "
        "max abs Δ tof (s) | notes |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in ("jaxflight", "jaxflight_tsit5", "numba_soa", "scipy_solve_ivp_loop"):
        r = rec[name]
        a, b = r.get("accuracy"), r.get("accuracy_vs_own_reference")
        cells = ["–"] * 3
        if a:
            cells = [
                f"{a[k]:.2e} ({b[k]:.1e})"
                for k in ("max_abs_err_range_m", "max_abs_err_drift_m", "max_abs_err_tof_s")
            ]
        steps = r.get("mean_steps", r.get("mean_rhs_evaluations"))
        lines.append(
            f"| {name} | {r['shots_per_s']:.4g} | {steps:.0f} | {' | '.join(cells)} | "
            f"{r['method']} |"
        )
    lines += [
        "",
        f"jaxflight: {rec['shots']} shots in {j['warm_s']:.1f} s warm, first call "
        f"{j['first_call_s']:.1f} s (compile ≈ {j['compile_s']:.1f} s), failed {j['failed']}; "
        f"range {j['range_mean']:.1f} ± {j['range_std']:.1f} m, drift {j['drift_mean']:.1f} "
        f"± {j['drift_std']:.1f} m. 10,000 shots incl. compilation ≈ "
        f"{rec['jaxflight_10000_shots_estimate_s']:.0f} s.",
        f"Ratios: jaxflight ÷ numba_soa {rec['jaxflight_over_numba_soa']:.2f}×, ÷ scipy loop "
        f"{rec['jaxflight_over_scipy']:.0f}×, ÷ jaxflight_tsit5 "
        f"{rec['jaxflight_over_jaxflight_tsit5']:.2f}×.",
        f"numba_soa vs jaxflight per shot: max |Δ range| {nb['vs_jaxflight_max_abs_range_m']:.2e} m, "
        f"|Δ drift| {nb['vs_jaxflight_max_abs_drift_m']:.2e} m, |Δ tof| "
        f"{nb['vs_jaxflight_max_abs_tof_s']:.2e} s, |Δ steps| {nb['vs_jaxflight_max_abs_steps']}; "
        f"failed {nb['failed']}; first call {nb['first_call_s']:.0f} s.",
        *[
            f"{name} ({rec[name]['method']}): {rec[name]['shots_per_s']:.1f} shots/s warm "
            f"({rec[name]['shots_per_s'] / nb['shots_per_s']:.2f}× numba_soa), first call "
            f"{rec[name]['first_call_s']:.1f} s, failed {rec[name]['failed']}; vs jaxflight per "
            f"shot max |Δ range| {rec[name]['vs_jaxflight_max_abs_range_m']:.1e} m, |Δ drift| "
            f"{rec[name]['vs_jaxflight_max_abs_drift_m']:.1e} m."
            for name in ("engine_xla", "engine_compiled")
            if name in rec
        ],
        f"Firing table ({rec['firing_table']['settings']}): {rec['firing_table']['elevations']} "
        f"elevations in {rec['firing_table']['warm_s']:.2f} s warm (first call "
        f"{rec['firing_table']['first_call_s']:.1f} s). Total {rec['total_s']:.0f} s.",
    ]
    with open(os.path.join(out_dir, stem + ".md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
