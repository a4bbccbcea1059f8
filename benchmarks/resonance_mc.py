"""Benchmark *resonance-mc*: Monte Carlo passage through roll–yaw resonance.

Table 1 missile (cruciform paper; 6000 m ISA 1976, Mach 0.78 — see README.md), fin cant
C_ℓ0 set so that the steady roll rate is p_ss = 3ω₁, released without spin (passage through
resonance), k₁ ~ U(0.02, 0.40) rad, k₂ ~ U(0, 0.05) rad, θ₁, θ₂, φ₀ ~ U(0, 2π), 20 s of
flight, coupled yaw–roll model, float64.

Compares, in one process and at equal accuracy (state at 20 s against a rtol 1e-11
Dopri8 reference: median error ≤ 1e-6 rad in ξ and ≤ 1e-6 relative in roll rate; samples
that diverge are excluded from the error statistics and counted separately):

1. jaxflight `run_chunk` (fixed-step DOP853 with the roll phasor, 0.08 s, no error control:
   the error-controlled default is benchmarked in `error_control.py`);
2. numba `prange`, the same method (same tableau, step, phasor and dense max of |ξ|);
3. numba `prange`, adaptive Dormand–Prince 5(4) per trajectory (phasor state);
4. scipy `solve_ivp` (DOP853, numba-compiled right-hand side) in a loop, extrapolated;
5. naive `jit(vmap(diffeqsolve))` (`jaxflight.simulate` under `eqx.filter_vmap`).

Run: `python benchmarks/resonance_mc.py` (full, ~15 min on 2 cores) or `--quick` (< 2 min).
Writes `benchmarks/results/resonance_mc_<date>.{md,json}`.
"""

import argparse
import datetime
import json
import math
import os
import platform
import resource
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402
import scipy.integrate  # noqa: E402

import jaxflight as jf  # noqa: E402
from jaxflight._ensemble import engine  # noqa: E402
from jaxflight._ensemble._integrators import TABLEAUS  # noqa: E402
from jaxflight._threads import default_threads  # noqa: E402

DURATION = 20.0


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def resonance_cl0(config):
    """C_ℓ0 giving p_ss = 3ω₁: solve p = 3ω₁(p) (a quadratic), then C_ℓ0 = −C_ℓp p d/V."""
    p = config.nondimensional()
    r = float(p.inertia_ratio)
    w02 = float(p.kt2 * p.Cma * (p.speed / p.diameter) ** 2)  # s⁻², < 0 (stable)
    # p/3 = ½[r p + √(r²p² − 4ω₀²)]  ⇒  p² = −9ω₀²/(1 − 3r)
    p_ss = math.sqrt(-9 * w02 / (1 - 3 * r))
    clp = float(config.aero.at(None).Clp) if hasattr(config.aero, "at") else -2.0
    return -clp * p_ss * float(p.diameter) / float(p.speed), p_ss


def draw(n, seed):
    rng = np.random.default_rng(seed)
    return dict(
        k1=rng.uniform(0.02, 0.40, n),
        k2=rng.uniform(0.0, 0.05, n),
        theta1=rng.uniform(0, 2 * np.pi, n),
        theta2=rng.uniform(0, 2 * np.pi, n),
        roll_angle=rng.uniform(0, 2 * np.pi, n),
    )


def resolve(params, s):
    n = len(s["k1"])
    init = jf.ModalInitialState(**{k: jnp.asarray(v) for k, v in s.items()}, roll_rate=0.0)
    xi0, dxi0, phi0, pbar0 = init.resolve(params)
    return xi0, dxi0, phi0, pbar0 + jnp.zeros(n)


# --------------------------------------------------------------------------------------
# numba baselines: the same physics (cruciform eqs. 2.2, 2.3, 2.18, 2.19, 2.29), phasor
# state (ξ, μ, z) complex and (φ, p̄) real.
# --------------------------------------------------------------------------------------
def param_vector(p):
    names = (
        "CNa CD Cma Cmq Cmad Cmpa CNgd2 Cmgd2 Cl0 Clp Clgd4 kt2 ka2 inertia_ratio "
        "trim_re trim_im path_rate"
    ).split()
    return np.array([float(getattr(p, k)) for k in names])


@numba.njit(cache=True, fastmath=False, inline="always")
def nb_rhs(xi, mu, z, pb, P):
    CNa, CD, Cma, Cmq, Cmad, Cmpa, CNgd2, Cmgd2, Cl0, Clp, Clgd4 = (
        P[0],
        P[1],
        P[2],
        P[3],
        P[4],
        P[5],
        P[6],
        P[7],
        P[8],
        P[9],
        P[10],
    )
    kt2, ka2, ir, trim, path = P[11], P[12], P[13], P[14] + 1j * P[15], P[16]
    z2 = z * z
    z4 = z2 * z2
    cx = xi.conjugate()
    c3 = cx * cx * cx * z4
    force = -(CNa - CD) * xi - 1j * path + CNgd2 * c3
    moment = (-1j * Cma + Cmpa * pb) * xi + 1j * Cma * trim * z + 1j * Cmgd2 * c3
    dxi = 1j * mu + force
    dmu = (1j * ir * pb + CD) * mu + kt2 * (moment - 1j * Cmad * dxi + Cmq * mu)
    x2 = xi * xi
    induced = (x2 * x2 * (z4.conjugate())).imag
    dpb = ka2 * (Cl0 + Clp * pb + Clgd4 * induced) + CD * pb
    return dxi, dmu, 1j * pb * z, pb, dpb


@numba.njit(cache=True, parallel=True)
def nb_fixed(xi0, mu0, phi0, pb0, P, A, B, C, h, nsteps, lim2, m):
    """Fixed-step explicit RK (tableau A, B, C) per trajectory, FSAL derivative, Hermite
    dense max of |ξ| at m points per step, freeze at |ξ| > limit. Same method as the engine."""
    n = xi0.shape[0]
    S = B.shape[0]
    out_xi = np.empty(n, np.complex128)
    out_pb = np.empty(n, np.float64)
    out_max = np.empty(n, np.float64)
    out_res = np.zeros(n, np.int64)
    for j in numba.prange(n):
        xi, mu, z, phi, pb = xi0[j], mu0[j], np.exp(1j * phi0[j]), phi0[j], pb0[j]
        kc = np.empty((S, 3), np.complex128)
        kr = np.empty((S, 2), np.float64)
        a, b_, c_, d_, e_ = nb_rhs(xi, mu, z, pb, P)
        kc[0, 0], kc[0, 1], kc[0, 2], kr[0, 0], kr[0, 1] = a, b_, c_, d_, e_
        amax = (xi * xi.conjugate()).real
        for _ in range(nsteps):
            for i in range(1, S):
                sx, sm, sz, sf, sp = xi, mu, z, phi, pb
                for q in range(i):
                    w = h * A[i, q]
                    if w != 0.0:
                        sx += w * kc[q, 0]
                        sm += w * kc[q, 1]
                        sz += w * kc[q, 2]
                        sf += w * kr[q, 0]
                        sp += w * kr[q, 1]
                a, b_, c_, d_, e_ = nb_rhs(sx, sm, sz, sp, P)
                kc[i, 0], kc[i, 1], kc[i, 2], kr[i, 0], kr[i, 1] = a, b_, c_, d_, e_
            nx, nm, nz, nf, npb = xi, mu, z, phi, pb
            for q in range(S):
                w = h * B[q]
                nx += w * kc[q, 0]
                nm += w * kc[q, 1]
                nz += w * kc[q, 2]
                nf += w * kr[q, 0]
                npb += w * kr[q, 1]
            nz = nz * (1.5 - 0.5 * (nz.real**2 + nz.imag**2))
            a, b_, c_, d_, e_ = nb_rhs(nx, nm, nz, npb, P)
            d0 = h * kc[0, 0]
            d1 = h * a
            a2 = (nx * nx.conjugate()).real
            for q in range(1, m):
                t = q / m
                xq = (
                    (2 * t**3 - 3 * t**2 + 1) * xi
                    + (t**3 - 2 * t**2 + t) * d0
                    + (-2 * t**3 + 3 * t**2) * nx
                    + (t**3 - t**2) * d1
                )
                a2 = max(a2, (xq * xq.conjugate()).real)
            xi, mu, z, phi, pb = nx, nm, nz, nf, npb
            kc[0, 0], kc[0, 1], kc[0, 2], kr[0, 0], kr[0, 1] = a, b_, c_, d_, e_
            amax = max(amax, a2)
            if a2 > lim2:
                out_res[j] = 1
                break
        out_xi[j], out_pb[j], out_max[j] = xi, pb, math.sqrt(amax)
    return out_xi, out_pb, out_max, out_res


_DP_C = np.array(list(TABLEAUS["dopri5"].c) + [1.0])
_DP_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
_DP_E = np.array([71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])


@numba.njit(cache=True, parallel=True)
def nb_adaptive(xi0, mu0, phi0, pb0, P, A, B, E, s1, rtol, atol, lim2, maxsteps):
    """Adaptive Dormand–Prince 5(4) per trajectory (FSAL, standard I controller)."""
    n = xi0.shape[0]
    out_xi = np.empty(n, np.complex128)
    out_pb = np.empty(n, np.float64)
    out_res = np.zeros(n, np.int64)
    out_steps = np.zeros(n, np.int64)
    for j in numba.prange(n):
        y = np.empty(7)
        y[0], y[1], y[2], y[3] = xi0[j].real, xi0[j].imag, mu0[j].real, mu0[j].imag
        z = np.exp(1j * phi0[j])
        y[4], y[5], y[6] = z.real, z.imag, pb0[j]
        phi = phi0[j]
        K = np.empty((7, 7))
        s, h = 0.0, 10.0

        def f(yy, kk, i):
            a, b_, c_, d_, e_ = nb_rhs(
                yy[0] + 1j * yy[1], yy[2] + 1j * yy[3], yy[4] + 1j * yy[5], yy[6], P
            )
            kk[i, 0], kk[i, 1], kk[i, 2], kk[i, 3] = a.real, a.imag, b_.real, b_.imag
            kk[i, 4], kk[i, 5], kk[i, 6] = c_.real, c_.imag, e_
            return d_

        dphi0 = f(y, K, 0)
        yt = np.empty(7)
        steps = 0
        while s < s1 and steps < maxsteps:
            h = min(h, s1 - s)
            dphis = np.empty(7)
            dphis[0] = dphi0
            for i in range(1, 7):
                for c in range(7):
                    acc = 0.0
                    for q in range(i):
                        acc += A[i, q] * K[q, c]
                    yt[c] = y[c] + h * acc
                sp = 0.0
                for q in range(i):
                    sp += A[i, q] * dphis[q]
                dphis[i] = f(yt, K, i)
            err = 0.0
            for c in range(7):
                e = 0.0
                for q in range(7):
                    e += E[q] * K[q, c]
                sc = atol + rtol * max(abs(y[c]), abs(yt[c]))
                err += (h * e / sc) ** 2
            err = math.sqrt(err / 7)
            steps += 1
            if err <= 1.0:
                s += h
                for c in range(7):
                    y[c] = yt[c]
                for q in range(7):
                    phi += h * B[q] * dphis[q]
                for c in range(7):
                    K[0, c] = K[6, c]
                dphi0 = dphis[6]
                r = math.sqrt(y[4] ** 2 + y[5] ** 2)
                y[4] /= r
                y[5] /= r
                if y[0] ** 2 + y[1] ** 2 > lim2:
                    out_res[j] = 1
                    break
            fac = 0.9 * (max(err, 1e-10)) ** -0.2
            h *= min(5.0, max(0.2, fac))
        out_xi[j] = y[0] + 1j * y[1]
        out_pb[j] = y[6]
        out_steps[j] = steps
    return out_xi, out_pb, out_res, out_steps


@numba.njit(cache=True, parallel=True)
def nb_adaptive_linear(xi0, mu0, pb0, P, A, B, E, s1, rtol, atol, lim2, maxsteps):
    """Adaptive Dormand–Prince 5(4) per trajectory for the linear model at constant spin
    (no trim, no Maple–Synge terms: the roll orientation cannot act, so only ξ and μ are
    integrated and a spinning shell's step follows its yaw modes), FSAL, I controller."""
    n = xi0.shape[0]
    out_xi = np.empty(n, np.complex128)
    out_res = np.zeros(n, np.int64)
    out_steps = np.zeros(n, np.int64)
    one = 1.0 + 0.0j
    for j in numba.prange(n):
        y = np.empty(4)
        y[0], y[1], y[2], y[3] = xi0[j].real, xi0[j].imag, mu0[j].real, mu0[j].imag
        pb = pb0[j]
        K = np.empty((7, 4))
        s, h = 0.0, 10.0

        def f(yy, kk, i):
            a, b_, _, _, _ = nb_rhs(yy[0] + 1j * yy[1], yy[2] + 1j * yy[3], one, pb, P)
            kk[i, 0], kk[i, 1], kk[i, 2], kk[i, 3] = a.real, a.imag, b_.real, b_.imag

        f(y, K, 0)
        yt = np.empty(4)
        steps = 0
        while s < s1 and steps < maxsteps:
            h = min(h, s1 - s)
            for i in range(1, 7):
                for c in range(4):
                    acc = 0.0
                    for q in range(i):
                        acc += A[i, q] * K[q, c]
                    yt[c] = y[c] + h * acc
                f(yt, K, i)
            err = 0.0
            for c in range(4):
                e = 0.0
                for q in range(7):
                    e += E[q] * K[q, c]
                sc = atol + rtol * max(abs(y[c]), abs(yt[c]))
                err += (h * e / sc) ** 2
            err = math.sqrt(err / 4)
            steps += 1
            if err <= 1.0:
                s += h
                for c in range(4):
                    y[c] = yt[c]
                for c in range(4):
                    K[0, c] = K[6, c]
                if y[0] ** 2 + y[1] ** 2 > lim2:
                    out_res[j] = 1
                    break
            fac = 0.9 * (max(err, 1e-10)) ** -0.2
            h *= min(5.0, max(0.2, fac))
        out_xi[j] = y[0] + 1j * y[1]
        out_steps[j] = steps
    return out_xi, out_res, out_steps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sample counts (< 2 min)")
    ap.add_argument("--chunks", type=int, default=None, help="engine chunks (default 10; quick 2)")
    ap.add_argument(
        "--chunk-size", type=int, default=None, help="samples per chunk (10,000; quick 2,000)"
    )
    ap.add_argument(
        "--accuracy-samples", type=int, default=None, help="reference samples (200; quick 24)"
    )
    ap.add_argument(
        "--scipy-samples", type=int, default=None, help="scipy loop samples (100; quick 4)"
    )
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    args = ap.parse_args()
    q = args.quick
    n_chunks = args.chunks or (2 if q else 10)
    chunk = args.chunk_size or (2000 if q else 10_000)
    n_acc = args.accuracy_samples or (16 if q else 200)
    n_scipy = args.scipy_samples or (4 if q else 100)
    n_vmap = 8 if q else 200
    n_numba = 2000 if q else 10_000
    t_start = time.time()
    load0 = os.getloadavg()
    rec = dict(
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        python=sys.version.split()[0],
        jax=jax.__version__,
        numba=numba.__version__,
        load_before=load0,
        quick=q,
    )

    # ---------------- dgemm peak ----------------
    a = np.random.default_rng(0).standard_normal((2000, 2000))
    a @ a
    t = time.perf_counter()
    reps = 3
    for _ in range(reps):
        a @ a
    rec["dgemm_gflops"] = reps * 2 * 2000**3 / (time.perf_counter() - t) / 1e9

    # ---------------- problem ----------------
    case = jf.table1()
    cl0, p_ss = resonance_cl0(case.config)
    cfg = eqx.tree_at(lambda c: c.aero, case.config, case.config.aero.replace(Cl0=cl0))
    params = cfg.nondimensional()
    rec["Cl0"], rec["p_ss"] = cl0, p_ss
    # The fixed-step engine (no error control), so that the numba rows run the same
    # method; the error-controlled default is measured by `error_control.py`.
    settings = engine.EnsembleSettings(duration=DURATION, error_control=False)
    s1 = float(params.arclength_of(DURATION))
    rec["engine"] = dict(
        method=settings.method,
        dt=settings.step,
        steps=settings.num_steps,
        tile=settings.tile,
        aoa_substeps=settings.aoa_substeps,
        threads=default_threads(),
        compiler_options=engine.COMPILER_OPTIONS,
    )
    rec["numba_threads"] = numba.get_num_threads()

    # ---------------- reference ----------------
    acc = draw(n_acc, seed=123)
    sim = eqx.filter_jit(
        lambda i: jf.simulate(
            jf.CoupledYawRoll(),
            params,
            i,
            duration=DURATION,
            ts=jnp.array([0.0, DURATION]),
            rtol=1e-11,
            atol=1e-13,
            solver=diffrax.Dopri8(),
        )
    )
    t = time.time()
    ref = [
        sim(jf.ModalInitialState(**{k: float(v[i]) for k, v in acc.items()})) for i in range(n_acc)
    ]
    rec["reference_s"] = time.time() - t
    rxi = np.array([complex(r.xi[-1]) for r in ref])
    rp = np.array([float(r.roll_rate[-1]) for r in ref])
    rres = np.array([int(r.result) for r in ref])
    xi0, dxi0, phi0, pbar0 = resolve(params, acc)
    mu0 = np.asarray(jf.rate_from_xi_rate(xi0, dxi0, jnp.exp(1j * phi0), params))

    def errors(xi, p, res):
        ok = (np.asarray(res) == 0) & (rres == 0)
        ex = np.abs(np.asarray(xi) - rxi)[ok]
        ep = np.abs(np.asarray(p) / rp - 1)[ok]
        return dict(
            n_compared=int(ok.sum()),
            n_diverged=int((np.asarray(res) == 1).sum()),
            result_mismatch=int((np.asarray(res) != rres).sum()),
            xi_median=float(np.median(ex)),
            xi_p95=float(np.percentile(ex, 95)),
            roll_median=float(np.median(ep)),
            roll_p95=float(np.percentile(ep, 95)),
        )

    rec["reference_diverged"] = int((rres == 1).sum())
    methods = {}

    # ---------------- jaxflight engine ----------------
    rss0 = rss_mb()
    o = engine.run_chunk(jf.CoupledYawRoll(), params, xi0, dxi0, phi0, pbar0, settings)
    methods["jaxflight"] = dict(errors=errors(o.final_xi, o.final_roll_rate, o.result))
    traces0 = engine.trace_count()
    t_all = time.time()
    c_all = time.process_time()
    per_chunk = []
    lock = div = 0
    for k in range(n_chunks):
        sk = draw(chunk, seed=1000 + k)
        init = resolve(params, sk)
        t = time.time()
        out = engine.run_chunk(jf.CoupledYawRoll(), params, *init, settings)
        out.max_total_aoa.block_until_ready()
        per_chunk.append(time.time() - t)
        lock += int(np.sum(out.lock_in))
        div += int(np.sum(out.result == 1))
    wall = time.time() - t_all
    cpu = time.process_time() - c_all
    steady = float(np.median(per_chunk[1:])) if n_chunks > 1 else per_chunk[0]
    methods["jaxflight"].update(
        samples=n_chunks * chunk,
        chunk=chunk,
        wall_total_s=wall,
        cpu_total_s=cpu,
        compile_s=max(per_chunk[0] - steady, 0.0),
        recompilations=engine.trace_count() - traces0 - 1,
        traj_per_s=chunk / steady,
        peak_rss_increase_mb=rss_mb() - rss0,
        bytes_per_sample_model=engine.bytes_per_sample(jf.CoupledYawRoll(), settings),
        lock_in=lock,
        diverged=div,
    )
    # FLOP count of one step, from XLA's cost analysis of a single DOP853 step on N samples.
    from jaxflight._ensemble._integrators import rk_step
    from jaxflight._ensemble.engine_forms import form_of

    form = form_of(jf.CoupledYawRoll())
    ys, const = form.init(params, xi0, dxi0, phi0, pbar0)
    kk = form.rhs(0.0, ys, (params, const))
    fl = (
        jax.jit(
            lambda y, k, gate: rk_step(
                TABLEAUS["dop853"], form.rhs, 0.0, y, k, 1.0, (params, const), gate=gate
            )
        )
        .lower(ys, kk, jnp.asarray(True))
        .compile()
        .cost_analysis()
    )
    fl = fl[0] if isinstance(fl, list) else fl
    flops_step = float(fl.get("flops", float("nan"))) / n_acc
    methods["jaxflight"]["flops_per_sample"] = flops_step * settings.num_steps
    methods["jaxflight"]["gflops"] = (
        flops_step * settings.num_steps * methods["jaxflight"]["traj_per_s"] / 1e9
    )

    # ---------------- numba, same method ----------------
    tab = TABLEAUS["dop853"]
    A = np.zeros((tab.stages, tab.stages))
    for i, row in enumerate(tab.a):
        A[i, : len(row)] = row
    B = np.array(tab.b)
    Cc = np.array(tab.c)
    P = param_vector(params)
    h = s1 / settings.num_steps
    args_f = (P, A, B, Cc, h, settings.num_steps, settings.aoa_limit**2, settings.aoa_substeps)
    t = time.time()
    r = nb_fixed(np.asarray(xi0), mu0, np.asarray(phi0), np.asarray(pbar0), *args_f)
    comp = time.time() - t
    r = nb_fixed(np.asarray(xi0), mu0, np.asarray(phi0), np.asarray(pbar0), *args_f)
    e = errors(r[0], np.asarray(r[1]) * float(params.speed / params.diameter), r[3])
    sb = draw(n_numba, seed=7)
    xb, db, fb, pb = (np.asarray(v) for v in resolve(params, sb))
    mb = np.asarray(jf.rate_from_xi_rate(xb, db, np.exp(1j * fb), params))
    t = time.time()
    nb_fixed(xb, mb, fb, pb, *args_f)
    dt_nb = time.time() - t
    methods["numba_fixed_dop853"] = dict(
        errors=e, samples=n_numba, traj_per_s=n_numba / dt_nb, compile_s=comp
    )

    # ---------------- numba adaptive DP5 ----------------
    DA = np.zeros((7, 7))
    for i, row in enumerate(TABLEAUS["dopri5"].a):
        DA[i, : len(row)] = row
    DA[6, :6] = _DP_B[:6]
    rtol_a = 1e-8  # loosest power of ten meeting the accuracy target
    args_a = (P, DA, _DP_B, _DP_E, s1, rtol_a, 1e-10, settings.aoa_limit**2, 10_000_000)
    t = time.time()
    r = nb_adaptive(np.asarray(xi0), mu0, np.asarray(phi0), np.asarray(pbar0), *args_a)
    comp = time.time() - t
    r = nb_adaptive(np.asarray(xi0), mu0, np.asarray(phi0), np.asarray(pbar0), *args_a)
    e = errors(r[0], np.asarray(r[1]) * float(params.speed / params.diameter), r[2])
    n_ad = n_numba // 4
    t = time.time()
    ra = nb_adaptive(xb[:n_ad], mb[:n_ad], fb[:n_ad], pb[:n_ad], *args_a)
    dt_ad = time.time() - t
    methods["numba_adaptive_dopri5"] = dict(
        errors=e,
        samples=n_ad,
        traj_per_s=n_ad / dt_ad,
        compile_s=comp,
        rtol=rtol_a,
        mean_steps=float(np.mean(ra[3])),
    )

    # ---------------- scipy solve_ivp loop ----------------
    @numba.njit(cache=True)
    def f_sc(s, y, P):
        a, b_, c_, d_, e_ = nb_rhs(y[0] + 1j * y[1], y[2] + 1j * y[3], np.exp(1j * y[4]), y[5], P)
        return np.array([a.real, a.imag, b_.real, b_.imag, d_, e_])

    def ev(s, y, P):
        return y[0] ** 2 + y[1] ** 2 - settings.aoa_limit**2

    ev.terminal = True
    f_sc(0.0, np.zeros(6), P)
    rtol_s = 1e-8
    xs, ps, rs = [], [], []
    t = time.time()
    for i in range(min(n_scipy, n_acc)):
        y0 = np.array(
            [xi0[i].real, xi0[i].imag, mu0[i].real, mu0[i].imag, float(phi0[i]), float(pbar0[i])]
        )
        sol = scipy.integrate.solve_ivp(
            f_sc, (0, s1), y0, method="DOP853", rtol=rtol_s, atol=1e-10, args=(P,), events=ev
        )
        xs.append(sol.y[0, -1] + 1j * sol.y[1, -1])
        ps.append(sol.y[5, -1] * float(params.speed / params.diameter))
        rs.append(1 if sol.status == 1 else 0)
    dt_sc = time.time() - t
    m = len(xs)
    sub = dict(rxi=rxi, rp=rp, rres=rres)
    rxi, rp, rres = rxi[:m], rp[:m], rres[:m]
    e = errors(np.array(xs), np.array(ps), np.array(rs))
    rxi, rp, rres = sub["rxi"], sub["rp"], sub["rres"]
    methods["scipy_solve_ivp_loop"] = dict(
        errors=e,
        samples=m,
        traj_per_s=m / dt_sc,
        rtol=rtol_s,
        note="DOP853, numba RHS with exp(iφ); timed on these samples, extrapolated",
    )

    # ---------------- naive jit(vmap(diffeqsolve)) ----------------
    rtol_v = 1e-8

    @eqx.filter_jit
    def vm(s):
        init = jf.ModalInitialState(**s, roll_rate=0.0)
        return eqx.filter_vmap(
            lambda i: jf.simulate(
                jf.CoupledYawRoll(),
                params,
                i,
                duration=DURATION,
                ts=jnp.array([0.0, DURATION]),
                rtol=rtol_v,
                atol=1e-10,
            )
        )(init)

    sv = {k: jnp.asarray(v[:n_vmap]) for k, v in acc.items()} if n_vmap <= n_acc else None
    sv = sv or {k: jnp.asarray(v) for k, v in draw(n_vmap, 9).items()}
    t = time.time()
    sol = vm(sv)
    sol.xi.block_until_ready()
    comp = time.time() - t
    t = time.time()
    sol = vm(sv)
    sol.xi.block_until_ready()
    dt_v = time.time() - t
    entry = dict(
        samples=n_vmap, traj_per_s=n_vmap / dt_v, compile_s=max(comp - dt_v, 0), rtol=rtol_v
    )
    if n_vmap <= n_acc:
        mm = n_vmap
        sub = (rxi, rp, rres)
        rxi, rp, rres = rxi[:mm], rp[:mm], rres[:mm]
        entry["errors"] = errors(sol.xi[:, -1], sol.roll_rate[:, -1], sol.result)
        rxi, rp, rres = sub
    methods["jit_vmap_diffeqsolve"] = entry

    # ---------------- ratios / output ----------------
    jt = methods["jaxflight"]["traj_per_s"]
    for k, v in methods.items():
        v["jaxflight_speedup"] = jt / v["traj_per_s"]
    rec["methods"] = methods
    rec["load_after"] = os.getloadavg()
    rec["total_s"] = time.time() - t_start
    rec["peak_rss_mb"] = rss_mb()
    write(rec, args.out)


def write(rec, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    day = rec["date"][:10]
    base = os.path.join(out_dir, f"resonance_mc_{day}{'_quick' if rec['quick'] else ''}")
    with open(base + ".json", "w") as f:
        json.dump(rec, f, indent=2)
    lines = [
        f"# resonance-mc benchmark, {rec['date']}",
        "",
        f"Machine: {rec['machine']}; load average before {tuple(round(x, 2) for x in rec['load_before'])}, "
        f"after {tuple(round(x, 2) for x in rec['load_after'])} (shared machine: treat absolute "
        f"rates as ±30 % or worse; ratios are from the same run). jax {rec['jax']}, numba {rec['numba']}.",
        f"dgemm (numpy, 2000²): {rec['dgemm_gflops']:.1f} GFLOP/s. C_ℓ0 = {rec['Cl0']:.6f} "
        f"(p_ss = 3ω₁ = {rec['p_ss']:.3f} rad/s). Engine: {rec['engine']}; numba threads: "
        f"{rec.get('numba_threads')}.",
        f"Reference: Dopri8 rtol 1e-11 ({rec['reference_diverged']} of the accuracy samples diverge, "
        "excluded from errors).",
        "",
        "| method | traj/s | jaxflight speed-up | compile s | ξ err median / p95 (rad) | roll-rate rel err median / p95 | compared / diverged / mismatched |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k, v in rec["methods"].items():
        e = v.get("errors")
        es = (
            (
                f"{e['xi_median']:.1e} / {e['xi_p95']:.1e}",
                f"{e['roll_median']:.1e} / {e['roll_p95']:.1e}",
                f"{e['n_compared']} / {e['n_diverged']} / {e['result_mismatch']}",
            )
            if e
            else ("–", "–", "–")
        )
        lines.append(
            f"| {k} | {v['traj_per_s']:.4g} | {v['jaxflight_speedup']:.3g}× | "
            f"{v.get('compile_s', float('nan')):.2f} | {es[0]} | {es[1]} | {es[2]} |"
        )
    j = rec["methods"]["jaxflight"]
    lines += [
        "",
        f"jaxflight: {j['samples']} samples in {j['chunk']}-sample chunks, {j['wall_total_s']:.1f} s wall "
        f"including compilation ({j['cpu_total_s']:.1f} s CPU), recompilations across chunks: "
        f"{j['recompilations']}; lock-in {j['lock_in']}, diverged {j['diverged']}.",
        f"Achieved {j['gflops']:.2f} GFLOP/s ({100 * j['gflops'] / rec['dgemm_gflops']:.1f} % of dgemm); "
        f"{j['flops_per_sample']:.3g} FLOP per trajectory (XLA cost analysis).",
        f"Memory: peak RSS increase during the engine runs {j['peak_rss_increase_mb']:.0f} MB; model "
        f"working memory {j['bytes_per_sample_model']} bytes/sample (outputs ~100 bytes/sample); "
        f"process peak RSS {rec['peak_rss_mb']:.0f} MB. Total benchmark time {rec['total_s']:.0f} s.",
    ]
    with open(base + ".md", "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
