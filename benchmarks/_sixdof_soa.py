"""Structure-of-arrays numba baseline of the 6-DOF trajectory (benchmark `trajectory-mc`).

The same method as jaxflight's batched 6-DOF run, written for speed:

- the same equations (`jaxflight.six_dof_rhs` for a spin-stabilised shell: McCoy's
  axis-vector form with the non-rolling reference ê and the roll angle, 16 states), from
  the same case values (the raw `m1_105mm.toml` tables, ISA 1976 with jaxflight's layer
  constants, bilinear Mach × α_t tables with held ends);
- the same Runge–Kutta tableau (diffrax's, passed in as arrays: Tsit5, Dopri5 or Dopri8)
  and the same step-size controller as `diffrax.PIDController` (integral controller:
  factor `0.9 · r^{−1/order}` clipped to [1, 10] on an accepted step and [0.2, 0.9] on a
  rejected one; RMS error norm scaled by `atol + rtol · max(|y₀|, |y₁|)`; Hairer's
  initial step as diffrax's `_select_initial_step`);
- the same stops: ground impact (height crosses 0 downwards, located on the step's cubic
  Hermite interpolant by Newton, where diffrax uses the solver's own interpolant: both
  agree to far below the tolerance) and the divergence test (α_t beyond `aoa_limit`, axis
  pointing backwards, non-finite state).

Lanes of `L` samples are integrated side by side (every state component and stage is an
`(L,)` row, the sample loop innermost in every stage sum), each lane with its own time and
step; lane groups are distributed over threads by `numba.prange`. Fast-math without the
finite-math flags (`_numba_soa.FASTMATH`).

FLOPs (binary + − × ÷, sqrt, exp, asin, counted by hand from the statements below; index
arithmetic, comparisons and table searches not counted): one right-hand side ≈ 250 (the
equations ≈ 160, eight 1-D table interpolations ≈ 48, two bilinear tables ≈ 32, ISA ≈ 12);
one Tsit5 step (6 new stages, 21 nonzero stage coefficients over 16 states, update and
error estimate) ≈ 3,300; one Dopri8 step (13 new stages) ≈ 7,500.
"""

import math

import numba
import numpy as np
from _numba_soa import FASTMATH

_FM = FASTMATH


@numba.njit(fastmath=_FM, cache=True, inline="always")
def _interp(x, xs, ys):
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    i = 0
    while xs[i + 1] <= x:
        i += 1
    w = (x - xs[i]) / (xs[i + 1] - xs[i])
    return ys[i] + w * (ys[i + 1] - ys[i])


@numba.njit(fastmath=_FM, cache=True, inline="always")
def _bracket(x, grid):
    n = grid.shape[0]
    i = 0
    while i < n - 2 and grid[i + 1] <= x:
        i += 1
    w = (x - grid[i]) / (grid[i + 1] - grid[i])
    return i, min(max(w, 0.0), 1.0)


@numba.njit(fastmath=_FM, cache=True, inline="always")
def _bilinear(mach, aoa, ms, aa, v):
    i, u = _bracket(mach, ms)
    j, w = _bracket(aoa, aa)
    lo = (1 - w) * v[i, j] + w * v[i, j + 1]
    hi = (1 - w) * v[i + 1, j] + w * v[i + 1, j + 1]
    return (1 - u) * lo + u * hi


@numba.njit(fastmath=_FM, cache=True, inline="always")
def _isa(h, atm):
    """(density, speed of sound) of ISA 1976 at geometric altitude h: `atm` rows are the
    layer bases H_b, T_b, p_b, lapse (7 layers) and [R, γ, g₀, R_earth]."""
    r_air, gam, g0, re = atm[4, 0], atm[4, 1], atm[4, 2], atm[4, 3]
    h = min(max(h, -5000.0), 86000.0)
    big = re * h / (re + h)
    k = 0
    while k < 6 and atm[0, k + 1] <= big:
        k += 1
    hb, tb, pb, lapse = atm[0, k], atm[1, k], atm[2, k], atm[3, k]
    temp = tb + lapse * (big - hb)
    if lapse == 0.0:
        p = pb * math.exp(-g0 * (big - hb) / (r_air * tb))
    else:
        p = pb * (tb / temp) ** (g0 / (r_air * lapse))
    return p / (r_air * temp), math.sqrt(gam * r_air * temp)


@numba.njit(fastmath=_FM, cache=True, inline="always")
def _rhs(Y, l, F, k, P, T1, N1, T2M, T2A, T2V, N2, atm, wz, kcd, kcma):
    """d/dt of the 16 states of lane `l` of `Y` into `F[k, :, l]` (six_dof_rhs, shell)."""
    d, m, ix, iy, g = P[0], P[1], P[2], P[3], P[4]
    ux, uy, uz = Y[3, l], Y[4, l], Y[5, l]
    ax, ay, az = Y[6, l], Y[7, l], Y[8, l]
    hx, hy, hz = Y[9, l], Y[10, l], Y[11, l]
    rx, ry, rz = Y[13, l], Y[14, l], Y[15, l]
    na = math.sqrt(ax * ax + ay * ay + az * az)
    xx, xy, xz = ax / na, ay / na, az / na
    rho, sound = _isa(P[5] + Y[1, l], atm)
    vx, vy, vz = ux, uy, uz - wz
    v2 = vx * vx + vy * vy + vz * vz
    vs = math.sqrt(v2)
    va = vx * xx + vy * xy + vz * xz
    cx = vy * xz - vz * xy
    cy = vz * xx - vx * xz
    cz = vx * xy - vy * xx
    sin2 = (cx * cx + cy * cy + cz * cz) / v2
    aoa = 0.0 if sin2 < 1e-20 else math.asin(math.sqrt(sin2))
    mach = vs / sound
    # 1-D tables: rows CD, CD2, CLa, CLa2, Cma, Cma2, Cmq, Clp (T1[i] = (mach, values), n_i)
    cd = kcd * _interp(mach, T1[0, 0, : N1[0]], T1[0, 1, : N1[0]])
    cd += _interp(mach, T1[1, 0, : N1[1]], T1[1, 1, : N1[1]]) * sin2
    cla = _interp(mach, T1[2, 0, : N1[2]], T1[2, 1, : N1[2]])
    cla += _interp(mach, T1[3, 0, : N1[3]], T1[3, 1, : N1[3]]) * sin2
    cma = kcma * _interp(mach, T1[4, 0, : N1[4]], T1[4, 1, : N1[4]])
    cma += _interp(mach, T1[5, 0, : N1[5]], T1[5, 1, : N1[5]]) * sin2
    cmq = _interp(mach, T1[6, 0, : N1[6]], T1[6, 1, : N1[6]])
    clp = _interp(mach, T1[7, 0, : N1[7]], T1[7, 1, : N1[7]])
    n0m, n0a, n1m, n1a = N2[0], N2[1], N2[2], N2[3]
    cnpa = _bilinear(mach, aoa, T2M[0, :n0m], T2A[0, :n0a], T2V[0, :n0m, :n0a])
    cmpa = _bilinear(mach, aoa, T2M[1, :n1m], T2A[1, :n1a], T2V[1, :n1m, :n1a])
    hax = hx * xx + hy * xy + hz * xz
    spin = (iy / ix) * hax
    q = 0.5 * rho * math.pi * d * d / 4
    a1 = -cd * vs
    a2 = cla * v2
    a3 = -cla * va
    a4 = d * cnpa * spin
    fx = q * (a1 * vx + a2 * xx + a3 * vx + a4 * cx)
    fy = q * (a1 * vy + a2 * xy + a3 * vy + a4 * cy)
    fz = q * (a1 * vz + a2 * xz + a3 * vz + a4 * cz)
    b1 = vs * cma
    b2 = d * vs * cmq
    b3 = d * cmpa * spin
    b4 = d * vs * clp * spin
    qd = q * d
    mx = qd * (b1 * cx + b2 * (hx - hax * xx) + b3 * (vx - va * xx) + b4 * xx)
    my = qd * (b1 * cy + b2 * (hy - hax * xy) + b3 * (vy - va * xy) + b4 * xy)
    mz = qd * (b1 * cz + b2 * (hz - hax * xz) + b3 * (vz - va * xz) + b4 * xz)
    dax = hy * xz - hz * xy
    day = hz * xx - hx * xz
    daz = hx * xy - hy * xx
    rd = -(rx * dax + ry * day + rz * daz)
    F[k, 0, l] = ux
    F[k, 1, l] = uy
    F[k, 2, l] = uz
    F[k, 3, l] = fx / m
    F[k, 4, l] = fy / m - g
    F[k, 5, l] = fz / m
    F[k, 6, l] = dax
    F[k, 7, l] = day
    F[k, 8, l] = daz
    F[k, 9, l] = mx / iy
    F[k, 10, l] = my / iy
    F[k, 11, l] = mz / iy
    F[k, 12, l] = spin
    F[k, 13, l] = rd * xx
    F[k, 14, l] = rd * xy
    F[k, 15, l] = rd * xz


@numba.njit(fastmath=_FM, cache=True, inline="always")
def _diverged(Y, l, wz, sin2_limit):
    ax, ay, az = Y[6, l], Y[7, l], Y[8, l]
    na = math.sqrt(ax * ax + ay * ay + az * az)
    xx, xy, xz = ax / na, ay / na, az / na
    vx, vy, vz = Y[3, l], Y[4, l], Y[5, l] - wz
    cx = vy * xz - vz * xy
    cy = vz * xx - vx * xz
    cz = vx * xy - vy * xx
    v2 = vx * vx + vy * vy + vz * vz
    fin = True
    for c in range(16):
        if not np.isfinite(Y[c, l]):
            fin = False
    back = (vx * xx + vy * xy + vz * xz) < 0 and sin2_limit < 1.0
    return (cx * cx + cy * cy + cz * cz) > sin2_limit * v2 or back or not fin


@numba.njit(parallel=True, fastmath=_FM, cache=True)
def kernel(
    Y0, WZ, KCD, KCMA, P, T1, N1, T2M, T2A, T2V, N2, atm, A, B, E, C, order, rtol, atol,
    t1, max_steps, sin2_limit, lanes, o_out,
):  # fmt: skip
    """Integrate the samples (columns of `Y0`, `(16, n)`, n a multiple of `lanes`) to
    impact. `A`, `B`, `E`, `C`: the tableau (stages S, FSAL: last stage = f(y₁)). Per
    sample `o_out[:, i]` = (range, drift, time of flight, steps, rejected, result) with
    result 0 landed, 1 diverged, 2 max steps, 3 reached t1."""
    n = Y0.shape[1]
    S = A.shape[0]
    L = lanes
    G = n // L
    for grp in numba.prange(G):
        o = grp * L
        Y = np.empty((16, L))
        U = np.empty((16, L))
        Yn = np.empty((16, L))
        K = np.empty((S, 16, L))
        t = np.zeros(L)
        h = np.zeros(L)
        act = np.ones(L, np.bool_)
        nst = np.zeros(L)
        nrej = np.zeros(L)
        res = np.zeros(L)
        for c in range(16):
            for l in range(L):
                Y[c, l] = Y0[c, o + l]
        # f(y₀) and Hairer's initial step (diffrax `_select_initial_step`).
        for l in range(L):
            i = o + l
            _rhs(Y, l, K, 0, P, T1, N1, T2M, T2A, T2V, N2, atm, WZ[i], KCD[i], KCMA[i])
            d0 = 0.0
            d1 = 0.0
            for c in range(16):
                sc = atol + abs(Y[c, l]) * rtol
                d0 += (Y[c, l] / sc) ** 2
                d1 += (K[0, c, l] / sc) ** 2
            d0 = math.sqrt(d0 / 16)
            d1 = math.sqrt(d1 / 16)
            small = d0 < 1e-5 or d1 < 1e-5
            h0 = 1e-6 if small else 0.01 * d0 / d1
            for c in range(16):
                U[c, l] = Y[c, l] + h0 * K[0, c, l]
            _rhs(U, l, K, 1, P, T1, N1, T2M, T2A, T2V, N2, atm, WZ[i], KCD[i], KCMA[i])
            d2 = 0.0
            for c in range(16):
                sc = atol + abs(Y[c, l]) * rtol
                d2 += ((K[1, c, l] - K[0, c, l]) / sc) ** 2
            d2 = math.sqrt(d2 / 16) / h0
            md = max(d1, d2)
            h1 = max(1e-6, h0 * 1e-3) if md <= 1e-15 else (0.01 / md) ** (1.0 / order)
            h[l] = min(100 * h0, h1)
        alive = True
        while alive:
            for i in range(1, S):
                for c in range(16):
                    for l in range(L):
                        U[c, l] = Y[c, l]
                    for j in range(i):
                        a = A[i, j]
                        if a != 0.0:
                            for l in range(L):
                                U[c, l] += h[l] * a * K[j, c, l]
                for l in range(L):
                    if act[l]:
                        _rhs(
                            U, l, K, i, P, T1, N1, T2M, T2A, T2V, N2, atm, WZ[o + l], KCD[o + l],
                            KCMA[o + l],
                        )  # fmt: skip
            for l in range(L):
                if not act[l]:
                    continue
                hl = h[l]
                err = 0.0
                for c in range(16):
                    y1 = Y[c, l]
                    e = 0.0
                    for j in range(S):
                        y1 += hl * B[j] * K[j, c, l]
                        e += hl * E[j] * K[j, c, l]
                    Yn[c, l] = y1
                    sc = atol + rtol * max(abs(Y[c, l]), abs(y1))
                    err += (e / sc) ** 2
                err = math.sqrt(err / 16)
                keep = err < 1.0
                if not np.isfinite(err):
                    keep = False
                    factor = 0.2
                elif err == 0.0:
                    factor = 10.0
                else:
                    inv = 1.0 / err
                    factor = 0.9 * inv ** (1.0 / order)
                    factor = min(max(factor, 1.0), 10.0) if keep else min(max(factor, 0.2), 0.9)
                nst[l] += 1
                if keep:
                    t_new = t[l] + hl
                    g0, g1 = Y[1, l], Yn[1, l]
                    if g0 > 0 and g1 <= 0 and t[l] > 0:
                        # Newton on the cubic Hermite of the height over the step.
                        f0, f1 = hl * K[0, 1, l], hl * K[S - 1, 1, l]
                        th = g0 / (g0 - g1)
                        for _ in range(20):
                            t2 = th * th
                            t3 = t2 * th
                            p = (
                                (2 * t3 - 3 * t2 + 1) * g0 + (t3 - 2 * t2 + th) * f0
                                + (-2 * t3 + 3 * t2) * g1 + (t3 - t2) * f1
                            )  # fmt: skip
                            dp = (
                                (6 * t2 - 6 * th) * g0 + (3 * t2 - 4 * th + 1) * f0
                                + (-6 * t2 + 6 * th) * g1 + (3 * t2 - 2 * th) * f1
                            )  # fmt: skip
                            th = min(max(th - p / dp, 0.0), 1.0)
                        t2 = th * th
                        t3 = t2 * th
                        w = (2 * t3 - 3 * t2 + 1, (t3 - 2 * t2 + th) * hl)
                        w2 = (-2 * t3 + 3 * t2, (t3 - t2) * hl)
                        for ci, col in ((0, 0), (2, 1)):
                            o_out[col, o + l] = (
                                w[0] * Y[ci, l] + w[1] * K[0, ci, l]
                                + w2[0] * Yn[ci, l] + w2[1] * K[S - 1, ci, l]
                            )  # fmt: skip
                        o_out[2, o + l] = t[l] + th * hl
                        res[l] = 0
                        act[l] = False
                    for c in range(16):
                        Y[c, l] = Yn[c, l]
                        K[0, c, l] = K[S - 1, c, l]  # FSAL
                    t[l] = t_new
                    if act[l] and _diverged(Y, l, WZ[o + l], sin2_limit):
                        res[l] = 1
                        act[l] = False
                    if act[l] and t_new >= t1:
                        res[l] = 3
                        act[l] = False
                    if not act[l] and res[l] != 0:
                        o_out[0, o + l] = Y[0, l]
                        o_out[1, o + l] = Y[2, l]
                        o_out[2, o + l] = t[l]
                else:
                    nrej[l] += 1
                h[l] = min(hl * factor, t1 - t[l]) if act[l] else 0.0
                if act[l] and nst[l] >= max_steps:
                    res[l] = 2
                    act[l] = False
            alive = False
            for l in range(L):
                alive = alive or act[l]
        for l in range(L):
            o_out[3, o + l] = nst[l]
            o_out[4, o + l] = nrej[l]
            o_out[5, o + l] = res[l]


TABLES_1D = ("CD", "CD2", "CLa", "CLa2", "Cma", "Cma2", "Cmq", "Clp")
TABLES_2D = ("CNpa", "Cmpa")


def pack_tables(aero: dict):
    """Raw `[aero]` tables of the case file as the kernel's padded arrays
    `(T1, N1, T2M, T2A, T2V, N2)`."""
    n1 = max(len(aero[k]["mach"]) for k in TABLES_1D)
    t1 = np.zeros((len(TABLES_1D), 2, n1))
    c1 = np.zeros(len(TABLES_1D), np.int64)
    for i, k in enumerate(TABLES_1D):
        ms, vs = np.asarray(aero[k]["mach"], float), np.asarray(aero[k]["values"], float)
        t1[i, 0, : len(ms)], t1[i, 1, : len(ms)], c1[i] = ms, vs, len(ms)
    nm = max(len(aero[k]["mach"]) for k in TABLES_2D)
    na = max(len(aero[k]["aoa"]) for k in TABLES_2D)
    t2m, t2a, t2v = np.zeros((2, nm)), np.zeros((2, na)), np.zeros((2, nm, na))
    c2 = np.zeros(4, np.int64)
    for i, k in enumerate(TABLES_2D):
        ms, aa = np.asarray(aero[k]["mach"], float), np.asarray(aero[k]["aoa"], float)
        t2m[i, : len(ms)], t2a[i, : len(aa)] = ms, aa
        t2v[i, : len(ms), : len(aa)] = np.asarray(aero[k]["values"], float)
        c2[2 * i], c2[2 * i + 1] = len(ms), len(aa)
    return t1, c1, t2m, t2a, t2v, c2


def atmosphere_array():
    """ISA 1976 layer constants as `_isa` reads them (jaxflight's own values)."""
    from jaxflight import _atmosphere as a

    atm = np.zeros((5, 8))
    atm[0, :7] = a._H_BASE[:7]
    atm[0, 7] = a._H_BASE[7]
    atm[1, :7], atm[2, :7], atm[3, :7] = a._T_BASE[:7], a._P_BASE[:7], a._LAPSE
    atm[4, :4] = a._R, a._GAMMA, a._G0, a._R_EARTH
    return atm


def tableau_arrays(solver):
    """`(A (S, S), b_sol (S), b_error (S), c (S), order)` of a diffrax explicit RK solver."""
    import diffrax

    tab = solver.tableau
    S = tab.num_stages
    A = np.zeros((S, S))
    for i, row in enumerate(tab.a_lower):
        A[i + 1, : len(row)] = row
    C = np.concatenate([[0.0], tab.c])
    order = solver.order(diffrax.ODETerm(lambda t, y, a: y))
    return A, np.asarray(tab.b_sol), np.asarray(tab.b_error), C, float(order)
