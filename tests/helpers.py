"""Shared lists and helpers so that every generic test runs on every model."""

import jax.numpy as jnp
import numpy as np

import jaxflight as jf

#: Every model of the family, for generic tests (jit/vmap/grad/symmetry).
ALL_MODELS = [jf.CoupledYawRoll(), jf.PrescribedRoll(), jf.InducedRoll(), jf.LinearTricyclic()]
MODEL_IDS = [m.name for m in ALL_MODELS]


def linear_config(case, *, spin_free=True):
    """Table 1 with the Maple–Synge cubics (and, if `spin_free`, the roll drive) zeroed."""
    changes = dict(CNgd2=0.0, Cmgd2=0.0, Clgd4=0.0)
    if spin_free:
        changes.update(Cl0=0.0, Clp=0.0)
    aero = case.config.aero.replace(**changes)
    return jf.Configuration(case.config.vehicle, case.config.flight, aero)


def epicyclic_closed_form(params, xi0, dxi0, pbar, s):
    """Exact solution of the linear, constant-spin first-order system (ξ, μ).

    d/ds [ξ, μ] = A [ξ, μ]; eigen-decomposition in numpy (independent of the package's
    own linear theory), ξ(s) = Σ c_j v_j[0] e^{λ_j s}.
    """
    p = {
        k: float(getattr(params, k))
        for k in ("CNa", "CD", "Cma", "Cmq", "Cmad", "Cmpa", "kt2", "inertia_ratio")
    }
    lift = p["CNa"] - p["CD"]
    big_p = p["inertia_ratio"] * pbar
    # ξ' = iμ − lift ξ
    a11, a12 = -lift, 1j
    # μ' = (iP + CD) μ + kt2[(−iCma + Cmpa p̄) ξ − iCmad ξ' + Cmq μ]
    a21 = p["kt2"] * ((-1j * p["Cma"] + p["Cmpa"] * pbar) - 1j * p["Cmad"] * a11)
    a22 = 1j * big_p + p["CD"] + p["kt2"] * (p["Cmq"] - 1j * p["Cmad"] * a12)
    a = np.array([[a11, a12], [a21, a22]])
    lam, vec = np.linalg.eig(a)
    mu0 = -1j * (dxi0 - a11 * xi0)
    coef = np.linalg.solve(vec, np.array([xi0, mu0]))
    s = np.asarray(s)
    return (vec[0, :, None] * coef[:, None] * np.exp(lam[:, None] * s[None, :])).sum(0)


def rel_err(a, b):
    """max |a − b| / max |b|."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def as_complex(x):
    return jnp.asarray(x) + 0j


#: Standard gravity, m/s² (ISA 1976).
G0 = 9.80665


def isa_troposphere(h):
    """ISA 1976 below 11 km, written out from the standard's constants: (ρ, a) at the
    geometric altitude `h` (m)."""
    r0, lapse, t0, p0 = 6356766.0, -0.0065, 288.15, 101325.0
    gas = 8314.32 / 28.9644
    big_h = r0 * h / (r0 + h)
    temp = t0 + lapse * big_h
    pressure = p0 * (temp / t0) ** (-G0 / (gas * lapse))
    return pressure / (gas * temp), np.sqrt(1.4 * gas * temp)
