"""Benchmark *engine-speed*: jaxflight's batched engine against a strong hand-written baseline
of the same method, on resonance-mc, the Table 1 spin-up past resonance and the .308 shell.

Cases (as `error_control.py`): `resonance_mc` (Table 1 missile, p_ss = 3ω₁, released
without spin, 20 s, coupled model), `table1_spin_up` (Table 1 missile spinning up past
resonance, 8 s, k₁ ~ U(0.02, 0.4), coupled), `shell_308` (McCoy's .308 bullet, 0.2 s,
linear model: the roll phasor is not integrated).

Rows, all on the same chunk of samples, timed interleaved (row after row, repetition after
repetition), median of `--reps` (≥ 5) repetitions, warm-up (compilation) excluded, float64
and float32:

- `jaxflight`: `jf.run_chunk` at its defaults (error control on: a-priori step level,
  refinement, flags; all cores; the compiled backend where a C compiler is found);
- `jaxflight_xla`: the same with `backend = "xla"` (the XLA program);
- `numba_soa`: the same method written for speed (`_numba_soa.py`): DOP853 fixed steps at
  the step level jaxflight's error control chose for each sample (read from its
  `step_level` output; samples grouped by level), the same engine state (ξ, μ, the roll
  phasor z = e^{iφ} renormalised once per step, φ, p̄), the same Hairer 5th/3rd-order error
  ratio per step, the same dense max |ξ| on the cubic Hermite interpolant at
  `aoa_substeps` points, masking of stopped samples, divergence stop, non-finite check and
  lock-in test. Lane groups of `--lanes` samples side by side (structure of arrays, sample
  loop innermost, tableau unrolled, real arithmetic, fast-math without the finite-math
  flags), `prange` over lane groups on `--threads` threads.
- `numba_naive` (float64, coupled cases): `resonance_mc.nb_fixed`, one trajectory per
  `prange` iteration, complex scalars, `fastmath=False`, no error estimate.

Each baseline's max α_T, final roll rate and classification (result code, lock-in) are
compared with jaxflight's on every sample of the chunk; the maximum differences are printed.

**FLOPs per sample-step, counted from the method** (the generated statements of one step,
`_numba_soa.count_flops`: binary + − × ÷ and sqrt; printed per case by the script):

| part | coupled, phasor (resonance_mc, table1) | linear, no phasor (shell_308) |
| --- | --- | --- |
| right-hand side, one evaluation | 91 | 33 |
| × 12 evaluations (11 stages + the end point, FSAL) | 1,092 | 396 |
| stage sums y + h Σ_j a_ij k_j (7 components; 4 for the shell: p̄' = 0, φ unused) | 777 | 444 |
| update y + h Σ b_j k_j (8 components; 5) + phasor renormalisation (7) | 143 | 85 |
| error estimates (E5, E3, nonzero weights) + scaled RMS norm + Hairer combination | 326 | 206 |
| dense output (7 interior Hermite points of ξ) + end point | 126 | 126 |
| events (7 crossing times, finiteness sum, lock-in ω₁ test) | 37 | 32 |
| **total** | **2,501** | **1,289** |

("Useful" sample-steps: per sample, the steps at its level up to its stop time; every row's
GFLOP/s uses the same count, so the ratios equal the throughput ratios.) The dgemm rate of
numpy (`--gemm`² float64, and sgemm for float32) is measured in the same run, and each row's
rate is given as % of it.

Run: `python benchmarks/engine_speed.py [--quick]` (quick: 1,024 samples; with the numba
kernels cached its time is mostly jaxflight's compilation, ~5 min on a loaded 2-core machine). Writes `benchmarks/results/engine_speed_<date>[_quick].{md,json}`.
"""

import argparse
import dataclasses
import datetime
import functools
import json
import math
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numba  # noqa: E402
import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

from _numba_soa import FASTMATH, Emitter, compile_module  # noqa: E402
from error_control import CASES, MODELS  # noqa: E402

import jaxflight as jf  # noqa: E402
from jaxflight._ensemble import compiled  # noqa: E402
from jaxflight._ensemble._integrators import TABLEAUS  # noqa: E402
from tests.reference_flight import CASES as CASE_DIR, Raw, modal_samples  # noqa: E402

PARAM_NAMES = "CLA CD CMA CMQ CMAD CMPA CNGD2 CMGD2 CL0 CLP CLGD4 KT2 KA2 IR TRR TRI PATH".split()


def param_vector(params, dtype):
    """The kernel's parameter vector (`PARAM_NAMES`) from NondimensionalParameters."""
    g = {k: float(np.asarray(getattr(params, k))) for k in params.__dataclass_fields__}
    v = dict(
        CLA=g["CNa"] - g["CD"],
        CD=g["CD"],
        CMA=g["Cma"],
        CMQ=g["Cmq"],
        CMAD=g["Cmad"],
        CMPA=g["Cmpa"],
        CNGD2=g["CNgd2"],
        CMGD2=g["Cmgd2"],
        CL0=g["Cl0"],
        CLP=g["Clp"],
        CLGD4=g["Clgd4"],
        KT2=g["kt2"],
        KA2=g["ka2"],
        IR=g["inertia_ratio"],
        TRR=g["trim_re"],
        TRI=g["trim_im"],
        PATH=g["path_rate"],
    )
    return np.array([v[k] for k in PARAM_NAMES], dtype)


# --------------------------------------------------------------------------------------
# Kernel generation
# --------------------------------------------------------------------------------------
def _rhs(em, v, o, phasor, nonlinear, free_roll):
    """Emit the right-hand side (cruciform paper eqs. 2.2, 2.3, 2.18, 2.19, 2.29 in the
    engine's phasor form) at the scalars `v[comp]`; returns the derivative names."""

    def f(t):
        em.flop(t, "rhs")

    two, m2 = em.const(2.0), em.const(-2.0)
    xr, xi, mr, mi, pb = v["xr"], v["xi"], v["mr"], v["mi"], v["pb"]
    cubic = nonlinear and phasor
    if phasor:
        zr, zi = v["zr"], v["zi"]
    if cubic:
        f(f"{o}z2r = {zr} * {zr} - {zi} * {zi}")
        f(f"{o}z2i = {two} * {zr} * {zi}")
        f(f"{o}z4r = {o}z2r * {o}z2r - {o}z2i * {o}z2i")
        f(f"{o}z4i = {two} * {o}z2r * {o}z2i")
        f(f"{o}q2r = {xr} * {xr} - {xi} * {xi}")  # conj(ξ)²
        f(f"{o}q2i = {m2} * {xr} * {xi}")
        f(f"{o}q3r = {o}q2r * {xr} + {o}q2i * {xi}")  # conj(ξ)³
        f(f"{o}q3i = {o}q2i * {xr} - {o}q2r * {xi}")
        f(f"{o}c3r = {o}q3r * {o}z4r - {o}q3i * {o}z4i")  # conj(ξ)³ z⁴
        f(f"{o}c3i = {o}q3r * {o}z4i + {o}q3i * {o}z4r")
        f(f"{o}fr = CNGD2 * {o}c3r - CLA * {xr}")
        f(f"{o}fi = CNGD2 * {o}c3i - CLA * {xi} - PATH")
    else:
        f(f"{o}fr = NCLA * {xr}")
        f(f"{o}fi = NCLA * {xi} - PATH")
    f(f"{o}cp = CMPA * {pb}")
    if phasor:
        mr_ = f"{o}cp * {xr} + CMA * {xi} - (CMATR * {zi} + CMATI * {zr})"
        mi_ = f"{o}cp * {xi} - CMA * {xr} + (CMATR * {zr} - CMATI * {zi})"
    else:
        mr_ = f"{o}cp * {xr} + CMA * {xi} - CMATI"
        mi_ = f"{o}cp * {xi} - CMA * {xr} + CMATR"
    if cubic:
        mr_ += f" - CMGD2 * {o}c3i"
        mi_ += f" + CMGD2 * {o}c3r"
    f(f"{o}mr = {mr_}")
    f(f"{o}mi = {mi_}")
    f(f"{o}dxr = {o}fr - {mi}")
    f(f"{o}dxi = {o}fi + {mr}")
    f(f"{o}P = IR * {pb}")
    f(f"{o}dmr = CD * {mr} - {o}P * {mi} + KT2 * ({o}mr + CMAD * {o}dxi + CMQ * {mr})")
    f(f"{o}dmi = {o}P * {mr} + CD * {mi} + KT2 * ({o}mi - CMAD * {o}dxr + CMQ * {mi})")
    d = dict(xr=f"{o}dxr", xi=f"{o}dxi", mr=f"{o}dmr", mi=f"{o}dmi", ph=pb)
    if phasor:
        f(f"{o}dzr = -({pb} * {zi})")
        f(f"{o}dzi = {pb} * {zr}")
        d.update(zr=f"{o}dzr", zi=f"{o}dzi")
    if free_roll:
        if cubic:
            f(f"{o}x4r = {o}q2r * {o}q2r - {o}q2i * {o}q2i")  # ξ⁴ (conj of conj(ξ)²)²
            f(f"{o}x4i = {m2} * {o}q2r * {o}q2i")
            f(f"{o}ind = {o}x4i * {o}z4r - {o}x4r * {o}z4i")  # Im(ξ⁴ conj(z)⁴)
            f(f"{o}dpb = KA2 * (CL0 + CLP * {pb} + CLGD4 * {o}ind) + CD * {pb}")
        else:
            f(f"{o}dpb = KA2 * (CL0 + CLP * {pb}) + CD * {pb}")
        d["pb"] = f"{o}dpb"
    return d


def yaw_roll_kernel(phasor, nonlinear, free_roll, substeps, lanes, dtype, method="dop853"):
    """Generate, compile and return `(kernel, flops_per_step_by_part, n_components)`.

    `kernel(Y, P, h, nsteps, lim2, tol, rtol, atol, unstable, a2max, result, s_stop, s_out,
    emax, steps)`: `Y` `(C, n)` state (overwritten with the final state), `n` a multiple of
    `lanes`; per-sample outputs as the engine's carry; `steps[g]` steps run by lane group g.
    """
    tab = TABLEAUS[method]
    S = tab.stages
    em = Emitter(dtype)
    comps = ["xr", "xi", "mr", "mi"] + (["zr", "zi"] if phasor else []) + ["ph", "pb"]
    C = len(comps)
    ci = {c: i for i, c in enumerate(comps)}
    const_deriv = set() if free_roll else {"pb"}  # p̄' = 0: p̄ is not combined
    zero, one = em.const(0.0), em.const(1.0)
    inf = em.const(math.inf)
    L = lanes

    em.line("@numba.njit(parallel=True, fastmath=_FM, cache=True)")
    em.line(
        "def kernel(Y, P, h, nsteps, lim2, tol, rtol, atol, unstable, o_a2max, o_result, "
        "o_sstop, o_sout, o_emax, o_steps, lanes):"
    )
    em.indent()
    for i, k in enumerate(PARAM_NAMES):
        em.line(f"{k} = P[{i}]")
    em.line("NCLA = -CLA")
    em.line("CMATR = CMA * TRR")
    em.line("CMATI = CMA * TRI")
    em.line(f"M4 = {em.const(4.0)} * KT2 * CMA")
    # The lane count is a run-time argument: a literal trip count makes LLVM unroll every
    # sample loop completely (minutes of compilation) instead of vectorising it.
    em.line("L = lanes")
    em.line("G = Y.shape[1] // L")
    em.line("for g in numba.prange(G):")
    em.indent()
    em.line("o = g * L")
    em.line(f"Yl = np.empty(({C}, L), _DT)")
    em.line(f"U = np.empty(({C}, L), _DT)")
    em.line(f"K = np.empty(({S}, {C}, L), _DT)")
    em.line("act = np.empty(L, np.bool_)")
    em.line("res = np.zeros(L, np.int32)")
    for a in ("a2m", "sst", "sou", "emx"):
        em.line(f"{a} = np.zeros(L, _DT)")
    # ---- initial state, first derivative, flags
    em.line("for l in range(L):")
    em.indent()
    for c in comps:
        em.line(f"v_{c} = Y[{ci[c]}, o + l]")
        em.line(f"Yl[{ci[c]}, l] = v_{c}")
    d = _rhs(em, {c: f"v_{c}" for c in comps}, "r_", phasor, nonlinear, free_roll)
    em.line("fin = np.isfinite(" + " + ".join(f"v_{c}" for c in comps) + ")")
    for c in comps:
        em.line(f"K[0, {ci[c]}, l] = {d.get(c, zero)} if fin else {zero}")
    em.line("a2 = v_xr * v_xr + v_xi * v_xi")
    em.line("dv = fin and a2 > lim2")
    em.line("un = fin and (not dv) and unstable[o + l]")
    em.line("res[l] = 3 if not fin else (1 if dv else (4 if un else 0))")
    em.line("act[l] = fin and (not dv) and (not un)")
    em.line(f"a2m[l] = a2 if fin else {zero}")
    em.line(f"emx[l] = {inf} if un else {zero}")
    em.dedent()
    em.flops.clear()  # the set-up is not part of a step
    # ---- steps
    em.line("steps = 0")
    em.line(f"sn = {zero}")
    em.line("for it in range(nsteps):")
    em.indent()
    em.line("s = sn * h")
    em.line("s_new = s + h")
    em.line("for l in range(L):")  # masking: benign state for stopped samples
    em.indent()
    em.line("a = act[l]")
    benign = dict(xr=zero, xi=zero, mr=zero, mi=zero, zr=one, zi=zero, pb=zero)
    for c in comps:
        src = f"Yl[{ci[c]}, l]"
        em.line(
            f"U[{ci[c]}, l] = {src} if a else {benign[c]}"
            if c in benign
            else f"U[{ci[c]}, l] = {src}"
        )
        em.line(f"K[0, {ci[c]}, l] = K[0, {ci[c]}, l] if a else {zero}")
    em.dedent()

    def combo(coeffs, c, cat, base=None):
        terms = [(w, j) for j, w in enumerate(coeffs) if w != 0.0 and j < S]
        b = base or f"U[{ci[c]}, l]"
        if not terms:
            return b
        s_ = " + ".join(f"{em.const(w)} * K[{j}, {ci[c]}, l]" for w, j in terms)
        return f"{b} + h * ({s_})"

    for i in range(1, S):
        em.line("for l in range(L):")
        em.indent()
        for c in comps:
            if c == "ph":
                continue  # φ does not enter the right-hand side
            if c in const_deriv:
                em.line(f"v_{c} = U[{ci[c]}, l]")
            else:
                em.flop(f"v_{c} = {combo(tab.a[i], c, 'stages')}", "stages")
        d = _rhs(em, {c: f"v_{c}" for c in comps}, "r_", phasor, nonlinear, free_roll)
        for c in comps:
            em.line(f"K[{i}, {ci[c]}, l] = {d.get(c, zero)}")
        em.dedent()
    # ---- update, end-point derivative, error, dense output, events, carry
    em.line("for l in range(L):")
    em.indent()
    for c in comps:
        if c in const_deriv:
            em.line(f"n_{c} = U[{ci[c]}, l]")
        else:
            em.flop(f"n_{c} = {combo(tab.b, c, 'update')}", "update")
    w = {c: f"n_{c}" for c in comps}
    if phasor:
        em.flop("r2 = n_zr * n_zr + n_zi * n_zi", "update")
        em.flop(f"fz = {em.const(1.5)} - {em.const(0.5)} * r2", "update")
        em.flop("w_zr = n_zr * fz", "update")
        em.flop("w_zi = n_zi * fz", "update")
        w.update(zr="w_zr", zi="w_zi")
    dk = _rhs(em, w, "e_", phasor, nonlinear, free_roll)
    for row_i, row in enumerate(tab.error):
        em.line(f"acc{row_i} = {zero}")
        for c in comps:
            if c in const_deriv:
                continue  # its estimate is exactly 0
            terms = [(cf, j) for j, cf in enumerate(row) if cf != 0.0]
            parts = []
            for cf, j in terms:
                kk = f"K[{j}, {ci[c]}, l]" if j < S else dk.get(c, zero)
                parts.append(f"{em.const(cf)} * {kk}")
            em.flop(f"e{row_i}_{c} = h * (" + " + ".join(parts) + ")", "error")
            if row_i == 0:
                em.flop(f"sc_{c} = atol + rtol * max(abs(U[{ci[c]}, l]), abs(n_{c}))", "error")
            em.flop(f"t = e{row_i}_{c} / sc_{c}", "error")
            em.flop(f"acc{row_i} = acc{row_i} + t * t", "error")
        em.flop(f"sq{row_i} = acc{row_i} * {em.const(1.0 / C)}", "error")
    if len(tab.error) == 2:
        em.flop(f"den = sq0 + {em.const(0.01)} * sq1", "error")
        em.flop(f"r = sq0 / np.sqrt(den) if den > {zero} else {zero}", "error")
    else:
        em.flop("r = np.sqrt(sq0)", "error")
    em.line(f"r = r if np.isfinite(r) else {inf}")
    # dense |ξ|² at θ = j/m on the Hermite cubic of (ξ, ξ') at the step ends
    m = substeps
    em.flop("d0r = h * K[0, 0, l]", "dense")
    em.flop("d0i = h * K[0, 1, l]", "dense")
    em.flop(f"d1r = h * {dk['xr']}", "dense")
    em.flop(f"d1i = h * {dk['xi']}", "dense")
    em.line("crossed = False")
    em.line(f"a2 = {zero}")
    em.line("scr = s_new")
    pts = []
    for j in range(1, m):
        t = j / m
        c00, c10, c01, c11 = (
            2 * t**3 - 3 * t**2 + 1,
            t**3 - 2 * t**2 + t,
            -2 * t**3 + 3 * t**2,
            t**3 - t**2,
        )
        for part, x0, d0, x1, d1 in (
            ("r", "U[0, l]", "d0r", w["xr"], "d1r"),
            ("i", "U[1, l]", "d0i", w["xi"], "d1i"),
        ):
            em.flop(
                f"p{part} = {em.const(c00)} * {x0} + {em.const(c10)} * {d0} + "
                f"{em.const(c01)} * {x1} + {em.const(c11)} * {d1}",
                "dense",
            )
        em.flop(f"aj{j} = pr * pr + pi * pi", "dense")
        pts.append((f"aj{j}", t))
    em.flop(f"aj{m} = {w['xr']} * {w['xr']} + {w['xi']} * {w['xi']}", "dense")
    pts.append((f"aj{m}", None))
    for a, t in pts:  # in order, up to the first point beyond the limit
        em.line(f"hit = (not crossed) and {a} > lim2")
        em.line(f"up = (not crossed) and (not hit) and {a} > a2")
        em.line(f"a2 = {a} if up else a2")
        if t is None:
            em.line("scr = s_new if hit else scr")
        else:
            em.flop(f"sj = s + {em.const(t)} * h", "events")
            em.line("scr = sj if hit else scr")
        em.line("crossed = crossed or hit")
    em.flop(
        "fsum = " + " + ".join([w[c] for c in comps] + [dk.get(c, zero) for c in comps if c in dk]),
        "events",
    )
    em.line("fin = np.isfinite(fsum)")
    em.line("a = act[l]")
    em.line("ok = a and fin")
    em.line("dv = ok and crossed")
    em.line("a2 = lim2 if dv else a2")
    em.line("keep = ok and (not dv)")
    em.line("bad = a and (not fin)")
    em.line("better = ok and a2 > a2m[l]")
    # lock-in: |p̄ − ω₁(p̄)| ≥ tol·|ω₁| (eq. 3.8, P = (I_x/I_y) p̄, M = k_t⁻² C*_mα)
    em.flop(f"Pn = IR * {w['pb']}", "events")
    em.flop("disc = Pn * Pn - M4", "events")
    em.flop(f"w1 = {em.const(0.5)} * (Pn + np.sqrt(max(disc, {zero})))", "events")
    em.flop(f"outside = abs({w['pb']} - w1) >= tol * abs(w1)", "events")
    for c in comps:
        em.line(f"Yl[{ci[c]}, l] = {w[c]} if keep else Yl[{ci[c]}, l]")
        em.line(f"K[0, {ci[c]}, l] = {dk.get(c, zero)} if keep else K[0, {ci[c]}, l]")
    em.line("res[l] = 1 if dv else (3 if bad else res[l])")
    em.line("sst[l] = scr if dv else (s_new if bad else sst[l])")
    em.line("a2m[l] = a2 if better else a2m[l]")
    em.line("sou[l] = s_new if (keep and outside) else sou[l]")
    em.line(f"emx[l] = max(emx[l], {inf} if bad else r) if a else emx[l]")
    em.line("act[l] = keep")
    em.dedent()
    em.line("steps += 1")
    em.line(f"sn = sn + {one}")  # per lane group, not per sample
    em.line("alive = False")
    em.line("for l in range(L):")
    em.line("    alive = alive or act[l]")
    em.line("if not alive:")
    em.line("    break")
    em.dedent()
    em.line("for l in range(L):")
    em.indent()
    for c in comps:
        em.line(f"Y[{ci[c]}, o + l] = Yl[{ci[c]}, l]")
    em.line("o_a2max[o + l] = a2m[l]")
    em.line("o_result[o + l] = res[l]")
    em.line("o_sstop[o + l] = sst[l]")
    em.line("o_sout[o + l] = sou[l]")
    em.line("o_emax[o + l] = emx[l]")
    em.dedent()
    em.line("o_steps[g] = steps")
    header = (
        "import numba\nimport numpy as np\n\n"
        f"_DT = np.{np.dtype(dtype).name}\n_FM = set({sorted(FASTMATH)!r})\ninf = float('inf')\n"
    )
    src = em.source(header)
    tag = f"yawroll_{'p' if phasor else 'n'}{'c' if nonlinear else 'l'}{'f' if free_roll else 'k'}_{np.dtype(dtype).name}_L{L}_m{m}"
    mod, _ = compile_module(src, tag)
    return mod.kernel, dict(em.flops), C, comps


def step_flops(flops):
    """Total FLOPs of one sample-step."""
    return sum(flops.values())


# --------------------------------------------------------------------------------------
# Drivers
# --------------------------------------------------------------------------------------
class Problem:
    """A benchmark case: parameters, model, settings and one chunk of samples."""

    def __init__(self, name, n, dtype, seed=2, duration=None, **settings):
        file, case_duration, pbar0, k1 = CASES[name]
        duration = case_duration if duration is None else duration
        self.name = name
        self.raw = Raw.load(file)
        self.params = jf.load_case(CASE_DIR / file).config.nondimensional()
        self.model = MODELS[self.raw.model]
        self.duration = duration
        self.dtype = dtype
        self.settings = jf.EnsembleSettings(
            duration=duration, aoa_limit=self.raw.aoa_limit, dtype=dtype, **settings
        )
        self.samples = modal_samples(self.raw, n, seed=seed, k1=k1, pbar0=pbar0)
        self.n = n
        p = self.params
        g = {k: float(np.asarray(getattr(p, k))) for k in p.__dataclass_fields__}
        self.g = g
        self.nonlinear = self.raw.model != "linear"
        self.free_roll = self.raw.model == "coupled"
        terms = ("trim_re", "trim_im") + (("CNgd2", "Cmgd2", "Clgd4") if self.nonlinear else ())
        self.phasor = any(g[t] != 0 for t in terms)
        self.s1 = float(p.arclength_of(duration))
        self.s_window = float(p.arclength_of(max(duration - self.settings.lock_in_window, 0.0)))

    def engine(self, backend="auto"):
        settings = dataclasses.replace(self.settings, backend=backend)
        out = jf.run_chunk(self.model, self.params, *self.samples, settings)
        jax.block_until_ready(out.result)
        return out

    def initial_state(self):
        """Engine state `(C, n)` at s = 0 in float64 (the model's own `initial_state`)."""
        xi0, dxi0, phi0, pb0 = self.samples
        y6 = np.asarray(self.model.initial_state(self.params, xi0, dxi0, phi0, pb0))
        rows = [y6[0], y6[1], y6[2], y6[3]]
        if self.phasor:
            rows += [np.cos(y6[4]), np.sin(y6[4])]
        rows += [y6[4], y6[5]]
        return np.array(rows)

    def unstable(self, levels, tableau):
        """The engine's start check: the step amplifies a decaying linear mode."""
        coeffs = tableau.stability_polynomial()
        pb0 = self.samples[3]
        s1, h0 = jf.exact_exponents(self.params, pb0)
        modes = [np.asarray(s1), np.asarray(h0)]
        if self.free_roll:
            modes.append(np.full(self.n, self.g["ka2"] * self.g["Clp"] + self.g["CD"] + 0j))
        h = self.s1 / (self.settings.num_steps * 2.0**levels)
        out = np.zeros(self.n, bool)
        for sig in modes:
            z = h * sig
            r = np.zeros_like(z)
            for c in reversed(coeffs):
                r = r * z + c
            out |= (np.real(sig) < 0) & (np.abs(r) > 1.0 + 1e-3)
        return out


class SoaRow:
    """The SoA numba baseline on a problem, at the given per-sample step levels."""

    def __init__(self, prob, levels, lanes, substeps):
        dt = np.dtype(prob.dtype)
        self.prob, self.levels, self.L = prob, np.asarray(levels), lanes
        self.kernel, self.flops, self.C, self.comps = yaw_roll_kernel(
            prob.phasor, prob.nonlinear, prob.free_roll, substeps, lanes, dt
        )
        self.P = param_vector(prob.params, dt)
        self.y0 = prob.initial_state().astype(dt)
        self.unst = prob.unstable(self.levels, TABLEAUS["dop853"])
        rtol, atol = prob.settings.tolerances
        self.consts = tuple(
            dt.type(x)
            for x in (prob.settings.aoa_limit**2, prob.settings.lock_in_tolerance, rtol, atol)
        )
        self.groups = []
        for lev in np.unique(self.levels):
            idx = np.flatnonzero(self.levels == lev)
            pad = (-len(idx)) % lanes
            full = np.concatenate([idx, np.full(pad, idx[0])])
            nsteps = prob.settings.num_steps * 2 ** int(lev)
            self.groups.append((idx, full, nsteps, dt.type(prob.s1 / nsteps)))

    def __call__(self):
        n, dt = self.prob.n, self.y0.dtype
        out = dict(
            a2max=np.empty(n, dt),
            result=np.empty(n, np.int32),
            s_stop=np.empty(n, dt),
            s_out=np.empty(n, dt),
            emax=np.empty(n, dt),
            y=np.empty((self.C, n), dt),
        )
        lane_steps = 0
        for idx, full, nsteps, h in self.groups:
            m = len(full)
            y = np.ascontiguousarray(self.y0[:, full])
            o = [np.empty(m, dt), np.empty(m, np.int32)] + [np.empty(m, dt) for _ in range(3)]
            steps = np.zeros(m // self.L, np.int64)
            self.kernel(
                y,
                self.P,
                h,
                nsteps,
                *self.consts[:2],
                *self.consts[2:],
                self.unst[full],
                *o,
                steps,
                self.L,
            )
            k = len(idx)
            for key, arr in zip(("a2max", "result", "s_stop", "s_out", "emax"), o):
                out[key][idx] = arr[:k]
            out["y"][:, idx] = y[:, :k]
            lane_steps += int(steps.sum()) * self.L
        g = self.prob.g
        res = out["result"]
        s_end = np.where(res == 0, self.prob.s1, out["s_stop"].astype(float))
        pb = out["y"][-1].astype(float)
        out["max_total_aoa"] = np.sqrt(out["a2max"].astype(float))
        out["final_roll_rate"] = pb * g["speed"] * np.exp(-g["CD"] * s_end) / g["diameter"]
        out["lock_in"] = (res == 0) & (out["s_out"] < self.prob.s_window)
        out["lane_steps"] = lane_steps
        return out


class NaiveRow:
    """`resonance_mc.nb_fixed` (scalar per trajectory) at the given step levels."""

    def __init__(self, prob, levels, substeps):
        import resonance_mc as rb

        self.rb, self.prob = rb, prob
        tab = TABLEAUS["dop853"]
        A = np.zeros((tab.stages, tab.stages))
        for i, row in enumerate(tab.a):
            A[i, : len(row)] = row
        self.tab = (A, np.array(tab.b), np.array(tab.c))
        self.P = rb.param_vector(prob.params)
        y = prob.initial_state()
        self.xi0, self.mu0 = y[0] + 1j * y[1], y[2] + 1j * y[3]
        self.phi0, self.pb0 = y[-2], y[-1]
        self.m = substeps
        self.groups = []
        for lev in np.unique(levels):
            idx = np.flatnonzero(levels == lev)
            nsteps = prob.settings.num_steps * 2 ** int(lev)
            self.groups.append((idx, nsteps, prob.s1 / nsteps))

    def __call__(self):
        n = self.prob.n
        res, amax, pb = np.empty(n, np.int64), np.empty(n), np.empty(n)
        lim2 = self.prob.settings.aoa_limit**2
        for idx, nsteps, h in self.groups:
            r = self.rb.nb_fixed(
                self.xi0[idx],
                self.mu0[idx],
                self.phi0[idx],
                self.pb0[idx],
                self.P,
                *self.tab,
                h,
                nsteps,
                lim2,
                self.m,
            )
            pb[idx], amax[idx], res[idx] = r[1], r[2], r[3]
        g = self.prob.g
        return dict(
            result=res,
            max_total_aoa=amax,
            final_roll_rate=pb * g["speed"] * np.exp(-g["CD"] * self.prob.s1) / g["diameter"],
        )


def _as_dict(out):
    """A jaxflight `ChunkOutputs` in the baselines' output form (dict of numpy arrays)."""
    if isinstance(out, dict):
        return out
    return dict(
        result=np.asarray(out.result),
        max_total_aoa=np.asarray(out.max_total_aoa, float),
        final_roll_rate=np.asarray(out.final_roll_rate, float),
        lock_in=np.asarray(out.lock_in),
        emax=np.asarray(out.error_ratio, float),
    )


def compare(ref, out):
    """Max differences of a baseline's outputs from jaxflight's (samples both successful)."""
    r0 = np.asarray(ref.result)
    r1 = np.asarray(out["result"])
    ok = (r0 == 0) & (r1 == 0)
    d_a = np.abs(np.asarray(ref.max_total_aoa, float)[ok] - out["max_total_aoa"][ok])
    p0 = np.asarray(ref.final_roll_rate, float)[ok]
    d_p = np.abs(out["final_roll_rate"][ok] - p0) / np.maximum(np.abs(p0), 1e-300)
    rec = dict(
        result_mismatch=int(np.sum(r0 != r1)),
        compared=int(ok.sum()),
        max_abs_diff_max_aoa=float(d_a.max()) if ok.any() else None,
        max_rel_diff_roll_rate=float(d_p.max()) if ok.any() else None,
    )
    if "lock_in" in out:
        rec["lock_in_mismatch"] = int(np.sum(np.asarray(ref.lock_in) != out["lock_in"]))
    if "emax" in out:
        e0 = np.asarray(ref.error_ratio, float)[ok]
        rec["max_rel_diff_error_ratio"] = (
            float(np.max(np.abs(out["emax"][ok] / e0 - 1))) if ok.any() else None
        )
    return rec


def useful_sample_steps(prob, out):
    """Σ over samples of the steps at its level up to its stop time (jaxflight's outputs)."""
    lev = np.asarray(out.step_level)
    frac = np.asarray(out.stop_time, float) / prob.duration
    return float(np.sum(np.ceil(prob.settings.num_steps * 2.0**lev * frac)))


def gemm_rate(n, dtype, reps=5):
    a = np.random.default_rng(0).standard_normal((n, n)).astype(dtype)
    a @ a
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        a @ a
        ts.append(time.perf_counter() - t)
    return 2 * n**3 / float(np.median(ts)) / 1e9


def run_case(name, dtype, n, reps, lanes, naive):
    prob = Problem(name, n, dtype)
    sub = prob.settings.aoa_substeps
    t = time.perf_counter()
    ref = prob.engine()  # compiles every level it needs
    compile_jf = time.perf_counter() - t
    levels = np.asarray(ref.step_level)
    t = time.perf_counter()
    soa = SoaRow(prob, levels, lanes, sub)
    soa()
    compile_soa = time.perf_counter() - t
    t = time.perf_counter()
    prob.engine("xla")
    compile_xla = time.perf_counter() - t
    rows = {
        "jaxflight": prob.engine,
        "jaxflight_xla": functools.partial(prob.engine, "xla"),
        "numba_soa": soa,
    }
    rec = dict(
        n=n,
        dtype=dtype,
        phasor=prob.phasor,
        model=prob.raw.model,
        base_steps=prob.settings.num_steps,
        step_levels=np.bincount(levels).tolist(),
        refined=int(np.sum(np.asarray(ref.refinements) > 0)),
        diverged=int(np.sum(np.asarray(ref.result) == 1)),
        lock_in=int(np.sum(np.asarray(ref.lock_in))),
        tolerances=prob.settings.tolerances,
        flops_per_step=step_flops(soa.flops),
        flops_by_part=dict(soa.flops),
        useful_sample_steps=useful_sample_steps(prob, ref),
        compile_s=dict(jaxflight=compile_jf, jaxflight_xla=compile_xla, numba_soa=compile_soa),
        backend="compiled" if compiled.available() else "xla",
        rows={},
    )
    if naive and prob.phasor and prob.free_roll and dtype == "float64":
        nv = NaiveRow(prob, levels, sub)
        t = time.perf_counter()
        nv()
        rec["compile_s"]["numba_naive"] = time.perf_counter() - t
        rows["numba_naive"] = nv
    for k, fn in rows.items():
        if k != "jaxflight":
            out = fn()
            rec["rows"][k] = dict(verify=compare(ref, _as_dict(out)))
        else:
            rec["rows"][k] = {}
    times = {k: [] for k in rows}
    for _ in range(reps):
        for k, fn in rows.items():
            t = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t)
    jt = float(np.median(times["jaxflight"]))
    for k in rows:
        med = float(np.median(times[k]))
        rec["rows"][k].update(
            times_s=times[k],
            median_s=med,
            traj_per_s=n / med,
            gflops=rec["flops_per_step"] * rec["useful_sample_steps"] / med / 1e9,
            jaxflight_over_row=(n / jt) / (n / med),
        )
    lane = soa()["lane_steps"]
    rec["soa_lane_steps_run"] = lane
    return rec


def write(rec, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    stem = f"engine_speed_{rec['date'][:10]}{'_quick' if rec['quick'] else ''}"
    with open(os.path.join(out_dir, stem + ".json"), "w") as f:
        json.dump(rec, f, indent=2)
    peak = rec["gemm_gflops"]
    lines = [
        f"# engine-speed benchmark ({rec['date']})",
        "",
        f"Machine: {rec['machine']}; load average before {rec['load_before']}, after "
        f"{rec['load_after']} (shared machine: absolute rates ±30 % or worse; ratios are from "
        f"one run, rows interleaved). jax {rec['jax']}, numba {rec['numba']}, numba threads "
        f"{rec['threads']}, lanes {rec['lanes']}, median of {rec['reps']} repetitions.",
        f"dgemm {peak['float64']:.1f} GFLOP/s, sgemm {peak['float32']:.1f} GFLOP/s "
        f"(numpy, {rec['gemm_n']}², same run).",
        "",
        "| case | dtype | row | traj/s | jaxflight ÷ row | GFLOP/s | % of gemm | "
        "max Δ max α_T (rad) | max rel Δ p | result / lock-in mismatches |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, c in rec["cases"].items():
        name, dtype = key.split(":")
        for row, v in c["rows"].items():
            vf = v.get("verify")
            ver = (
                (
                    f"{vf['max_abs_diff_max_aoa']:.1e}",
                    f"{vf['max_rel_diff_roll_rate']:.1e}",
                    f"{vf['result_mismatch']} / {vf.get('lock_in_mismatch', '–')}",
                )
                if vf
                else ("–", "–", "–")
            )
            lines.append(
                f"| {name} | {dtype} | {row} | {v['traj_per_s']:.4g} | "
                f"{v['jaxflight_over_row']:.2f} | {v['gflops']:.2f} | "
                f"{100 * v['gflops'] / peak[dtype]:.1f} | {ver[0]} | {ver[1]} | {ver[2]} |"
            )
    lines.append("")
    for key, c in rec["cases"].items():
        cs = {k: round(v, 1) for k, v in c["compile_s"].items()}
        lines.append(
            f"- {key}: {c['n']} samples, {c['base_steps']} base steps, step levels "
            f"{c['step_levels']} (refined {c['refined']}), diverged {c['diverged']}, lock-in "
            f"{c['lock_in']}; {c['flops_per_step']} FLOP/sample-step {c['flops_by_part']}; "
            f"compile s {cs}."
        )
    lines.append(f"\nTotal benchmark time {rec['total_s']:.0f} s.")
    with open(os.path.join(out_dir, stem + ".md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1,024 samples per case (< 1 min)")
    ap.add_argument("--samples", type=int, default=None, help="chunk size (8,192; quick 1,024)")
    ap.add_argument("--reps", type=int, default=5, help="timed repetitions per row (≥ 5)")
    ap.add_argument("--lanes", type=int, default=16, help="samples per lane group")
    ap.add_argument("--threads", type=int, default=2, help="numba threads")
    ap.add_argument("--gemm", type=int, default=2048, help="gemm size for the peak")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    args = ap.parse_args()
    n = args.samples or (1024 if args.quick else 8192)
    n = args.lanes * -(-n // args.lanes)
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    t0 = time.time()
    rec = dict(
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        jax=jax.__version__,
        numba=numba.__version__,
        threads=numba.get_num_threads(),
        lanes=args.lanes,
        reps=args.reps,
        quick=args.quick,
        load_before=open("/proc/loadavg").read().split()[:3],
        gemm_n=args.gemm,
        cases={},
    )
    rec["gemm_gflops"] = {
        "float64": gemm_rate(args.gemm, np.float64),
        "float32": gemm_rate(args.gemm, np.float32),
    }
    for name in args.cases.split(","):
        for dtype in args.dtypes.split(","):
            print(f"{name} {dtype} ...", flush=True)
            rec["cases"][f"{name}:{dtype}"] = run_case(
                name, dtype, n, args.reps, args.lanes, naive=True
            )
    rec["load_after"] = open("/proc/loadavg").read().split()[:3]
    rec["total_s"] = time.time() - t0
    write(rec, args.out)


if __name__ == "__main__":
    main()
