"""Benchmark *error-control*: the batched engine at its default (error-controlled) settings
on three cases, against an rtol 1e-11 reference, the previous fixed-step default, a numba
adaptive baseline and the scipy loop at the same tolerance.

Cases (the reference tests' cases, `tests/test_ensemble_reference.py`):

- `resonance_mc`: Table 1 missile with p_ss = 3ω₁, released without spin, 20 s;
- `table1_spin_up`: Table 1 missile spinning up to ~90 rad/s past resonance, 8 s,
  k₁ ~ U(0.02, 0.4) (the case on which the old fixed step called 81 % "diverged");
- `shell_308`: McCoy's .308 bullet, ~2,700 rad/s, 0.2 s (every sample "nonfinite" before).

Per case: the engine's throughput (trajectories/s, compilation excluded, all cores) and
its accuracy on `--accuracy` samples against `scipy.integrate.solve_ivp` (DOP853, rtol
1e-11) written from the raw case values (`tests/reference_flight.py`): classification
mismatches, max |Δ max α_T| (rad) and max relative Δ of the final roll rate over the
samples both call successful; the old default (fixed 0.08 s step, no error control)
the same way; on resonance-mc also the old engine at the step that the new default uses
(equal accuracy); the new default on the XLA backend (`new_default_xla`; the old rows run on
XLA as they did before the compiled backend existed); numba adaptive Dormand–Prince 5(4)
per trajectory (`resonance_mc.py`: the coupled cases with the phasor state, the shell's
linear model on ξ and μ at constant spin; all cores) and the scipy loop (DOP853 at the case's rtol
1e-8, atol 1e-10, numpy right-hand side), per trajectory, extrapolated.

Run: `python benchmarks/error_control.py [--quick]`. Writes
`benchmarks/results/error_control_<date>[_quick].{md,json}`.
"""

import argparse
import dataclasses
import datetime
import json
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import jaxflight as jf  # noqa: E402
from jaxflight._ensemble import engine  # noqa: E402
from jaxflight._ensemble._integrators import TABLEAUS  # noqa: E402
from tests.reference_flight import CASES as CASE_DIR, Raw, modal_samples, reference  # noqa: E402

CASES = {
    "resonance_mc": ("resonance_mc.toml", 20.0, 0.0, (0.02, 0.4)),
    "table1_spin_up": ("table1.toml", 8.0, 0.0, (0.02, 0.4)),
    "shell_308": ("mccoy_308.toml", 0.2, 2 * np.pi / 38.96103896103896, (0.005, 0.05)),
}
MODELS = {"coupled": jf.CoupledYawRoll(), "linear": jf.LinearTricyclic()}


def timed(fn, repeat=1):
    fn()  # compile (every refinement level the samples need)
    t = time.perf_counter()
    for _ in range(repeat):
        out = fn()
        jax.block_until_ready(out.result)
    return out, (time.perf_counter() - t) / repeat


def accuracy(out, refs):
    div = refs[:, 0].astype(bool)
    res = np.asarray(out.result)
    bad = ~np.isin(res, [0, 1])
    ok = ~div & (res == 0)
    d_aoa = np.abs(np.asarray(out.max_total_aoa)[ok] - refs[ok, 1])
    d_p = np.abs(np.asarray(out.final_roll_rate)[ok] / refs[ok, 2] - 1)
    return dict(
        misclassified=int(np.sum((res == 1) != div)),
        failed_or_nonfinite=int(np.sum(bad)),
        max_abs_err_max_aoa=float(d_aoa.max()) if ok.any() else None,
        median_abs_err_max_aoa=float(np.median(d_aoa)) if ok.any() else None,
        max_rel_err_roll_rate=float(d_p.max()) if ok.any() else None,
        reference_diverged=int(div.sum()),
        engine_diverged=int(np.sum(res == 1)),
    )


def scipy_loop(raw, samples, duration, n):
    """Seconds per trajectory of `solve_ivp` (DOP853, rtol 1e-8, atol 1e-10) with the same
    outputs as the engine (max |ξ| events, stop at the angle-of-attack limit)."""
    t = time.perf_counter()
    for i in range(n):
        reference(raw, *(x[i] for x in samples), duration, rtol=1e-8, atol=1e-10)
    return (time.perf_counter() - t) / n


def numba_adaptive(params, samples, duration, aoa_limit, linear=False):
    import resonance_mc as rb

    p = rb.param_vector(params)
    da = np.zeros((7, 7))
    for i, row in enumerate(TABLEAUS["dopri5"].a):
        da[i, : len(row)] = row
    da[6, :6] = rb._DP_B[:6]
    s1 = float(params.arclength_of(duration))
    xi0, dxi0, phi0, pb0 = (np.asarray(x) for x in samples)
    mu0 = np.asarray(jf.rate_from_xi_rate(xi0, dxi0, np.exp(1j * phi0), params))
    args = (p, da, rb._DP_B, rb._DP_E, s1, 1e-8, 1e-10, aoa_limit**2, 50_000_000)
    if linear:  # constant spin, no orientation terms: ξ and μ only
        assert not np.any(p[[14, 15]]), "the linear baseline has no trim"
        p = p.copy()
        p[[6, 7, 10]] = 0.0  # the linear model has no Maple–Synge cubics
        args = (p,) + args[1:]
        rb.nb_adaptive_linear(xi0[:2], mu0[:2], pb0[:2], *args)  # compile
        t = time.perf_counter()
        r = rb.nb_adaptive_linear(xi0, mu0, pb0, *args)
        return len(xi0) / (time.perf_counter() - t), float(np.mean(r[2]))
    rb.nb_adaptive(xi0[:2], mu0[:2], phi0[:2], pb0[:2], *args)  # compile
    t = time.perf_counter()
    r = rb.nb_adaptive(xi0, mu0, phi0, pb0, *args)
    return len(xi0) / (time.perf_counter() - t), float(np.mean(r[3]))


def run_case(name, n_time, n_acc, n_scipy, n_numba):
    file, duration, pbar0, k1 = CASES[name]
    raw = Raw.load(file)
    params = jf.load_case(CASE_DIR / file).config.nondimensional()
    model = MODELS[raw.model]
    new = engine.EnsembleSettings(duration=duration, aoa_limit=raw.aoa_limit)
    # The previous default (fixed 0.08 s step) as it ran: on XLA (the compiled backend is new).
    old = engine.EnsembleSettings(
        duration=duration, aoa_limit=raw.aoa_limit, error_control=False, backend="xla"
    )
    rec = dict(duration_s=duration, model=raw.model)

    acc = modal_samples(raw, n_acc, seed=1, k1=k1, pbar0=pbar0)
    t = time.perf_counter()
    refs = np.array([reference(raw, *(x[i] for x in acc), duration) for i in range(n_acc)])
    rec["reference_s_per_sample"] = (time.perf_counter() - t) / n_acc
    big = modal_samples(raw, n_time, seed=2, k1=k1, pbar0=pbar0)

    rows = (
        ("new_default", new),
        ("new_default_xla", dataclasses.replace(new, backend="xla")),
        ("old_default", old),
    )
    for label, st in rows:
        out_acc = engine.run_chunk(model, params, *acc, st)
        out, wall = timed(lambda st=st: engine.run_chunk(model, params, *big, st))
        rec[label] = dict(
            accuracy=accuracy(out_acc, refs),
            traj_per_s=n_time / wall,
            samples=n_time,
            error_ratio_quantiles=[float(q) for q in np.quantile(out.error_ratio, [0.5, 0.99, 1])],
            step_levels=np.bincount(np.asarray(out.step_level)).tolist(),
            refined=int(np.sum(np.asarray(out.refinements) > 0)),
        )
    if name == "resonance_mc":
        # The old engine at the step the new default takes for most samples (equal accuracy).
        level = int(
            np.bincount(np.asarray(engine.run_chunk(model, params, *big, new).step_level)).argmax()
        )
        dt = engine.DEFAULT_DT["dop853-phasor"] / 2**level
        eq = engine.EnsembleSettings(
            duration=duration, aoa_limit=raw.aoa_limit, error_control=False, dt=dt, backend="xla"
        )
        out_acc = engine.run_chunk(model, params, *acc, eq)
        out, wall = timed(lambda: engine.run_chunk(model, params, *big, eq))
        rec["old_engine_equal_step"] = dict(
            dt_s=dt, accuracy=accuracy(out_acc, refs), traj_per_s=n_time / wall, samples=n_time
        )
    rec["scipy_loop"] = dict(
        s_per_traj=scipy_loop(raw, big, duration, n_scipy), samples=n_scipy, rtol=1e-8
    )
    rec["scipy_loop"]["traj_per_s"] = 1 / rec["scipy_loop"]["s_per_traj"]
    if raw.model in ("coupled", "linear"):
        tps, steps = numba_adaptive(
            params,
            tuple(x[:n_numba] for x in big),
            duration,
            raw.aoa_limit,
            linear=raw.model == "linear",
        )
        rec["numba_adaptive_dopri5"] = dict(traj_per_s=tps, mean_steps=steps, samples=n_numba)
    rec["speedup_vs_scipy"] = rec["new_default"]["traj_per_s"] / rec["scipy_loop"]["traj_per_s"]
    return rec


def write(rec, out_dir, quick):
    os.makedirs(out_dir, exist_ok=True)
    stem = f"error_control_{datetime.date.today().isoformat()}{'_quick' if quick else ''}"
    with open(os.path.join(out_dir, stem + ".json"), "w") as f:
        json.dump(rec, f, indent=2)
    lines = [
        f"# error-control benchmark ({rec['date']})",
        "",
        f"Machine: {rec['machine']}; load before/after {rec['load_before']} / {rec['load_after']}.",
        "",
        "| case | engine | traj/s | misclassified | failed | max Δα_T (rad) | max rel Δp |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, c in rec["cases"].items():
        for label in ("new_default", "new_default_xla", "old_default", "old_engine_equal_step"):
            if label not in c:
                continue
            a = c[label]["accuracy"]
            lines.append(
                f"| {name} | {label} | {c[label]['traj_per_s']:.0f} | {a['misclassified']} | "
                f"{a['failed_or_nonfinite']} | {a['max_abs_err_max_aoa']} | "
                f"{a['max_rel_err_roll_rate']} |"
            )
        lines.append(
            f"| {name} | scipy loop (rtol 1e-8) | {c['scipy_loop']['traj_per_s']:.2f} | | | | |"
        )
        if "numba_adaptive_dopri5" in c:
            lines.append(
                f"| {name} | numba adaptive DP5 (rtol 1e-8) | "
                f"{c['numba_adaptive_dopri5']['traj_per_s']:.0f} | | | | |"
            )
    lines.append("")
    for name, c in rec["cases"].items():
        n = c["new_default"]
        lines.append(
            f"- {name}: speed-up vs scipy {c['speedup_vs_scipy']:.0f}×; error ratio "
            f"median/99 %/max {n['error_ratio_quantiles']}; step levels {n['step_levels']}; "
            f"refined {n['refined']} of {n['samples']}."
        )
    with open(os.path.join(out_dir, stem + ".md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sample counts")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    args = ap.parse_args()
    n_time, n_acc, n_scipy, n_numba = (256, 16, 3, 64) if args.quick else (4096, 200, 10, 512)
    rec = dict(
        date=datetime.datetime.now().isoformat(timespec="seconds"),
        machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        load_before=open("/proc/loadavg").read().split()[:3],
        quick=args.quick,
        cases={},
    )
    for name in args.cases.split(","):
        print(f"case {name} ...", flush=True)
        rec["cases"][name] = run_case(name, n_time, n_acc, n_scipy, n_numba)
    rec["load_after"] = open("/proc/loadavg").read().split()[:3]
    write(rec, args.out, args.quick)


if __name__ == "__main__":
    main()
