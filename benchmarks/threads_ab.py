"""Benchmark *threads A/B*: trajectory batches on one thread against one part per core.

A vmapped batch of adaptive trajectories is one XLA computation, and XLA-CPU runs one
computation on one core; `jaxflight/_threads.py` runs equal parts of the batch from
Python threads, concurrently, through the same compiled program. Rows, side by side in
one process, timed interleaved (one thread, then the default, repetition after
repetition), median of `--reps`, warm (the first calls, which compile, are reported
apart):

- `firing_table`: `jaxflight.firing_table` of `m1_105mm` (6-DOF, McCoy's 105 mm M1), 100
  elevations 45°–75°, the muzzle yaw rate and solver settings of `trajectory_mc.py`
  (Dopri8, rtol = atol = 1e-8), `threads=1` against the default (all cores).
- `contract_chunk`: `run_model_chunk` of 64 shots of `m1_105mm` with the muzzle velocity
  dispersed (σ = 2 m/s, seed 0) at the case's `[run]` settings, `threads=1` against the
  default.

Each row checks that both give bitwise the same ranges (the parts are dealt so that a
sample's result does not depend on them).

Run: `python benchmarks/threads_ab.py [--reps 5]`. Writes
`benchmarks/results/threads_ab_<date>.{md,json}`.
"""

import argparse
import dataclasses
import datetime
import json
import os
import platform
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))

import jaxflight as jf  # noqa: E402
from jaxflight._ensemble.contract_engine import run_model_chunk  # noqa: E402
from jaxflight._ensemble.sampling import apply_samples_model  # noqa: E402
from jaxflight._threads import default_threads  # noqa: E402

YAW_RATE = 3.64  # rad/s, as trajectory_mc.py (McCoy's muzzle yaw rate of the 70° run)


def firing_table_row():
    case = jf.load_case("m1_105mm")
    launch = eqx.tree_at(lambda la: la.yaw_rate, case.initial, (0.0, YAW_RATE))
    case = dataclasses.replace(case, initial=launch)
    settings = dict(solver="dopri8", rtol=1e-8, atol=1e-8, max_steps=8192)
    els = np.radians(np.linspace(45.0, 75.0, 100))
    return lambda threads: np.asarray(jf.firing_table(case, els, threads=threads, **settings).range)


def contract_chunk_row():
    case = jf.load_case("m1_105mm")
    v = case.initial.muzzle_velocity + np.random.default_rng(0).normal(0.0, 2.0, 64)
    params, y0 = apply_samples_model(case, case.model(), {"muzzle_velocity": jnp.asarray(v)})
    run = case.run
    settings = jf.EnsembleSettings(
        duration=run.duration, rtol=run.rtol, atol=run.atol, solver=run.solver
    )

    def f(threads):
        out = run_model_chunk(case.model(), params, y0, settings, threads=threads)
        return np.asarray(out.summaries["range"])

    return f


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    threads = default_threads()
    rec = dict(
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        machine=f"{platform.machine()}, {os.cpu_count()} CPUs",
        threads=threads,
        load_before=os.getloadavg(),
        rows={},
    )
    for name, make in (("firing_table", firing_table_row), ("contract_chunk", contract_chunk_row)):
        f = make()
        first, times, out = {}, {1: [], threads: []}, {}
        for t in (1, threads):
            a = time.perf_counter()
            out[t] = f(t)
            first[t] = time.perf_counter() - a
        for _ in range(args.reps):
            for t in (1, threads):
                a = time.perf_counter()
                r = f(t)
                times[t].append(time.perf_counter() - a)
                assert np.array_equal(r, out[1]), f"{name}: threads={t} changed a result"
        med = {t: statistics.median(v) for t, v in times.items()}
        rec["rows"][name] = dict(
            first_call_s=first, times_s=times, median_s=med, speedup=med[1] / med[threads]
        )
        print(
            f"{name}: 1 thread {med[1]:.2f} s, {threads} threads {med[threads]:.2f} s "
            f"({med[1] / med[threads]:.2f}x), bitwise equal",
            flush=True,
        )
    rec["load_after"] = os.getloadavg()
    day = rec["date"][:10]
    out_dir = os.path.join(HERE, "results")
    os.makedirs(out_dir, exist_ok=True)
    lines = [
        f"# threads A/B ({rec['date']})",
        "",
        f"Machine: {rec['machine']}; load average before {rec['load_before']}, after "
        f"{rec['load_after']}. jax {jax.__version__}. Median of {args.reps}, warm, "
        "interleaved; results bitwise equal on both rows.",
        "",
        f"| row | 1 thread (s) | {threads} threads (s) | speed-up | first calls (s) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, r in rec["rows"].items():
        m = r["median_s"]
        fc = ", ".join(f"{v:.1f}" for v in r["first_call_s"].values())
        lines.append(f"| {name} | {m[1]:.2f} | {m[threads]:.2f} | {r['speedup']:.2f}× | {fc} |")
    with open(os.path.join(out_dir, f"threads_ab_{day}.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(out_dir, f"threads_ab_{day}.json"), "w") as f:
        json.dump(rec, f, indent=2, default=str)


if __name__ == "__main__":
    main()
