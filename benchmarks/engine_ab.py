"""Benchmark *engine A/B*: the batched engine of an earlier revision against the working
tree's, side by side in one process, on the cases of `error_control.py`.

The earlier revision (`--rev`, default `main`) is exported with `git archive` into a
temporary directory as the package `jaxflight_base` (the package imports itself only
relatively, so the copy is self-contained) and both `run_chunk`s run on the same chunk of
samples (`tests.reference_flight.modal_samples`, seed 2), at their defaults (error
control on, all cores), compiled first, then timed interleaved: repetition after
repetition, base then new, median of `--reps`. Wall time and the process's CPU time
(`time.process_time`, both threads) are reported: on a shared, oversubscribed machine the
CPU time is the steadier measure of the work done. Every output (max α_T, final roll
rate, error ratio, stop time, result, step level, refinements, lock-in) is compared
sample by sample.

Run: `python benchmarks/engine_ab.py [--rev main] [--samples 2048] [--reps 5]
[--cases shell_308,resonance_mc] [--dtypes float64,float32]`. Writes
`benchmarks/results/engine_ab_<date>.{md,json}`.
"""

import argparse
import datetime
import importlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from error_control import CASES  # noqa: E402

import jaxflight as jf  # noqa: E402
from tests.reference_flight import CASES as CASE_DIR, Raw, modal_samples  # noqa: E402

FLOAT_OUTPUTS = ("max_total_aoa", "final_roll_rate", "error_ratio", "stop_time")
CODE_OUTPUTS = ("result", "step_level", "refinements", "lock_in")


def base_package(rev, where):
    """`jaxflight` at git revision `rev`, importable as `jaxflight_base`."""
    archive = subprocess.run(
        ["git", "-C", ROOT, "archive", rev, "jaxflight"], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", where], input=archive, check=True)
    os.rename(os.path.join(where, "jaxflight"), os.path.join(where, "jaxflight_base"))
    sys.path.insert(0, where)
    return importlib.import_module("jaxflight_base")


def runner(pkg, name, dtype, samples):
    file, duration, _, _ = CASES[name]
    raw = Raw.load(file)
    params = pkg.load_case(CASE_DIR / file).config.nondimensional()
    model = {"coupled": pkg.CoupledYawRoll(), "linear": pkg.LinearTricyclic()}[raw.model]
    settings = pkg.EnsembleSettings(duration=duration, aoa_limit=raw.aoa_limit, dtype=dtype)

    def run():
        out = pkg.run_chunk(model, params, *samples, settings)
        jax.block_until_ready(out.result)
        return out

    return run


def compare(a, b):
    rec = {}
    for k in FLOAT_OUTPUTS:
        x, y = np.asarray(getattr(a, k), float), np.asarray(getattr(b, k), float)
        fin = np.isfinite(x) & np.isfinite(y)
        rec[k] = dict(
            max_abs=float(np.max(np.abs(x[fin] - y[fin]), initial=0.0)),
            nonfinite_mismatch=int(np.sum(np.isfinite(x) != np.isfinite(y))),
        )
    for k in CODE_OUTPUTS:
        rec[k] = int(np.sum(np.asarray(getattr(a, k)) != np.asarray(getattr(b, k))))
    return rec


def run_case(base, name, dtype, n, reps):
    file, _, pbar0, k1 = CASES[name]
    samples = modal_samples(Raw.load(file), n, seed=2, k1=k1, pbar0=pbar0)
    rows = {"base": runner(base, name, dtype, samples), "new": runner(jf, name, dtype, samples)}
    outs, compile_s = {}, {}
    for k, fn in rows.items():
        t = time.perf_counter()
        outs[k] = fn()
        compile_s[k] = time.perf_counter() - t
    wall = {k: [] for k in rows}
    cpu = {k: [] for k in rows}
    for _ in range(reps):
        for k, fn in rows.items():
            t, c = time.perf_counter(), time.process_time()
            fn()
            wall[k].append(time.perf_counter() - t)
            cpu[k].append(time.process_time() - c)
    med = {k: float(np.median(v)) for k, v in wall.items()}
    cmed = {k: float(np.median(v)) for k, v in cpu.items()}
    levels = np.bincount(np.asarray(outs["new"].step_level)).tolist()
    return dict(
        n=n,
        dtype=dtype,
        step_levels=levels,
        refined=int(np.sum(np.asarray(outs["new"].refinements) > 0)),
        compile_s=compile_s,
        wall_s=wall,
        cpu_s=cpu,
        traj_per_s={k: n / v for k, v in med.items()},
        speedup_wall=med["base"] / med["new"],
        speedup_cpu=cmed["base"] / cmed["new"],
        verify=compare(outs["base"], outs["new"]),
        load_after=os.getloadavg(),
    )


def write(rec, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    stem = f"engine_ab_{rec['date'][:10]}"
    with open(os.path.join(out_dir, stem + ".json"), "w") as f:
        json.dump(rec, f, indent=2)
    lines = [
        f"# engine A/B: `{rec['rev']}` ({rec['rev_commit'][:9]}) vs the working tree "
        f"({rec['date']})",
        "",
        f"Machine: {rec['machine']}; load average before {rec['load_before']}. jax "
        f"{rec['jax']}; {rec['samples']} samples per case, median of {rec['reps']} "
        "interleaved repetitions, compilation excluded, 2 threads (the engine's default).",
        "",
        "| case | dtype | levels | base traj/s | new traj/s | new ÷ base (wall) | "
        "new ÷ base (CPU time) | max Δ max α_T | max Δ p | code mismatches | load after |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, c in rec["cases"].items():
        name, dtype = key.split(":")
        v = c["verify"]
        codes = sum(v[k] for k in CODE_OUTPUTS)
        lines.append(
            f"| {name} | {dtype} | {c['step_levels']} | {c['traj_per_s']['base']:.4g} | "
            f"{c['traj_per_s']['new']:.4g} | {c['speedup_wall']:.2f} | "
            f"{c['speedup_cpu']:.2f} | {v['max_total_aoa']['max_abs']:.1e} | "
            f"{v['final_roll_rate']['max_abs']:.1e} | {codes} | "
            f"{c['load_after'][0]:.1f} |"
        )
    with open(os.path.join(out_dir, stem + ".md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="main", help="git revision of the base engine")
    ap.add_argument("--samples", type=int, default=2048)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    args = ap.parse_args()
    commit = subprocess.run(
        ["git", "-C", ROOT, "rev-parse", args.rev], check=True, capture_output=True, text=True
    ).stdout.strip()
    rec = dict(
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        rev=args.rev,
        rev_commit=commit,
        machine=f"{platform.machine()}, {os.cpu_count()} CPUs",
        jax=jax.__version__,
        samples=args.samples,
        reps=args.reps,
        load_before=os.getloadavg(),
        cases={},
    )
    with tempfile.TemporaryDirectory() as where:
        base = base_package(args.rev, where)
        for name in args.cases.split(","):
            for dtype in args.dtypes.split(","):
                c = run_case(base, name, dtype, args.samples, args.reps)
                rec["cases"][f"{name}:{dtype}"] = c
                print(name, dtype, c["traj_per_s"], "cpu ×", round(c["speedup_cpu"], 3))
    write(rec, args.out)


if __name__ == "__main__":
    main()
