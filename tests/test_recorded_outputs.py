"""CLI outputs of the shipped cases against values recorded before the model-contract change.

`tests/data/recorded/` holds the JSON printed by `simulate --json`, `stability --json` and
`fit --json` (on a small synthetic data set, also stored there) and the per-sample results
of `mc` for a fixed seed, all recorded with the code as it was before the model contract
was introduced. Every number must agree to 1e-12 relative (wall times and paths excluded).

Re-record (only for an intended change of results) with
`PYTHONPATH=. python tests/test_recorded_outputs.py`.
"""

import contextlib
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxflight._cli import main

DATA = Path(__file__).parent / "data" / "recorded"
CASES = Path(__file__).parent.parent / "jaxflight" / "cases"
SHIPPED = ("table1", "mccoy_308", "resonance_mc")
#: Keys that legitimately differ between runs (timings, paths).
VOLATILE = {"wall_time_s", "case", "out", "out_file", "report"}
#: Keys added later by intended changes (outputs that state their units and the stop time);
#: their values are checked where they were introduced (tests/test_bad_input.py).
ADDED = {
    *("units", "final_time", "note"),
    # the error control of the batched engine (mc summary and per-sample variables)
    *("error_ratio", "step_level", "refinements", "rtol", "atol", "error_ratio_quantiles"),
    *("samples_over_tolerance", "samples_refined", "samples_shorter_step"),
}
RTOL = 1e-12


def _cli_json(argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(argv)
    return code, json.loads(buf.getvalue())


def _simulate(name):
    return _cli_json(["simulate", str(CASES / f"{name}.toml"), "--json"])


_IN_CHILD = """
import json, sys, tempfile
from pathlib import Path
import jax
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, sys.argv[1])
import test_recorded_outputs as t
with tempfile.TemporaryDirectory() as tmp:
    runs = t._runs(Path(tmp))
    print(json.dumps({name: runs[name]() for name in sys.argv[2:]}))
"""


def _in_child(*names):
    """Outputs `names` (keys of the recordings) computed in a child process at XLA's default
    optimisation level. The suite compiles at LLVM -O0 (tests/conftest.py), and an adaptive
    solve through the resonance passage reacts to the last bits: table1's final angle moved
    by 2e-8 relative there. The recording is of the program users run."""
    import jax

    env = dict(os.environ)
    env["XLA_FLAGS"] = env.get("JAXFLIGHT_TEST_USER_XLA_FLAGS", env.get("XLA_FLAGS", ""))
    # a cache beside the test session's (its own directory: the session's evicts entries),
    # never the user's
    if jax.config.jax_compilation_cache_dir:
        env["JAX_COMPILATION_CACHE_DIR"] = str(
            Path(jax.config.jax_compilation_cache_dir) / "default-opt"
        )
    else:
        env["JAXFLIGHT_NO_CACHE"] = "1"
    run = subprocess.run(
        [sys.executable, "-c", _IN_CHILD, str(Path(__file__).parent), *names],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    got = json.loads(run.stdout.strip().splitlines()[-1])
    return {name: tuple(value) for name, value in got.items()}


@pytest.fixture(scope="module")
def simulated():
    """`simulate --json` of the shipped cases (one child process)."""
    return _in_child(*(f"simulate_{name}" for name in SHIPPED))


def _stability(name):
    return _cli_json(["stability", str(CASES / f"{name}.toml"), "--json"])


def _fit():
    argv = ["fit", str(DATA / "fit_synth.csv"), "--case", str(CASES / "table1.toml")]
    return _cli_json([*argv, "--free", "Cma,Cmq", "--max-iter", "10", "--json"])


def _mc(tmp: Path):
    import xarray as xr

    out = tmp / "mc.nc"
    # The recording is of the fixed-step engine (before error control existed): the model
    # contract must leave it unchanged; error control is tested against references elsewhere.
    argv = ["mc", str(CASES / "resonance_mc.toml"), "--samples", "8", "--seed", "7"]
    # On the XLA backend, as recorded: the compiled kernel agrees with it to rounding only
    # (2e-12 relative in a final angle here; tests/test_compiled_kernel.py compares them).
    argv += ["--fixed-step", "--backend", "xla"]
    code, summary = _cli_json([*argv, "--out", str(out), "--no-progress", "--json"])
    with xr.open_dataset(out) as ds:
        per_sample = {k: np.asarray(v.values).tolist() for k, v in ds.data_vars.items()}
    return code, {"summary": summary, "per_sample": per_sample}


def _compare(got, want, path="$"):
    if isinstance(want, dict):
        assert isinstance(got, dict), path
        if path.endswith(".counts"):
            # Result codes added later (for trajectory models) appear with count 0.
            added = set(got) - set(want)
            assert all(got[k] == 0 for k in added), f"{path}: {got}"
            got = {k: v for k, v in got.items() if k not in added}
        keys = set(want) - VOLATILE
        assert keys == set(got) - VOLATILE - (ADDED - set(want)), (
            f"{path}: keys {sorted(set(got) ^ set(want))}"
        )
        for k in sorted(keys):
            _compare(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want)):
            _compare(g, w, f"{path}[{i}]")
    elif isinstance(want, bool) or want is None or isinstance(want, str):
        assert got == want, f"{path}: {got!r} != {want!r}"
    elif isinstance(want, int | float):
        if isinstance(want, float) and math.isnan(want):
            assert isinstance(got, float) and math.isnan(got), f"{path}: {got!r} is not NaN"
            return
        assert got == pytest.approx(want, rel=RTOL, abs=0.0), f"{path}: {got!r} != {want!r}"
    else:
        raise TypeError(f"{path}: unexpected recorded type {type(want).__name__}")


def _runs(tmp: Path) -> dict:
    """Every recorded output by its name, as a function computing it (`mc` writes to
    `tmp`): shared by the recorder and the child process of `_in_child`."""
    runs = {f"simulate_{n}": (lambda n=n: _simulate(n)) for n in SHIPPED}
    runs.update({f"stability_{n}": (lambda n=n: _stability(n)) for n in SHIPPED})
    runs["fit"] = _fit
    runs["mc"] = lambda: _mc(tmp)
    return runs


def _recorded(name):
    return json.loads((DATA / f"{name}.json").read_text())


@pytest.mark.parametrize("name", SHIPPED)
def test_simulate_outputs_unchanged(name, simulated):
    want = _recorded(f"simulate_{name}")
    code, got = simulated[f"simulate_{name}"]
    assert code == want["exit_code"]
    _compare(got, want["output"])


@pytest.mark.parametrize("name", SHIPPED)
def test_stability_outputs_unchanged(name):
    want = _recorded(f"stability_{name}")
    code, got = _stability(name)
    assert code == want["exit_code"]
    _compare(got, want["output"])


@pytest.mark.slow
def test_fit_outputs_unchanged():
    want = _recorded("fit")
    code, got = _in_child("fit")["fit"]
    assert code == want["exit_code"]
    _compare(got, want["output"])


@pytest.mark.slow
def test_mc_per_sample_unchanged():
    want = _recorded("mc")
    code, got = _in_child("mc")["mc"]
    assert code == want["exit_code"]
    _compare(got, want["output"])


def _record():
    import shutil
    import tempfile

    import jax

    jax.config.update("jax_enable_x64", True)
    DATA.mkdir(parents=True, exist_ok=True)
    if not (DATA / "fit_synth.csv").exists():
        main(
            [
                "synth",
                str(CASES / "table1.toml"),
                "--flights",
                "2",
                "--duration",
                "1.0",
                "--stations",
                "51",
                "--seed",
                "3",
                "--out",
                str(DATA / "fit_synth.csv"),
            ]
        )
    tmp = Path(tempfile.mkdtemp())
    for name, run in _runs(tmp).items():
        code, out = run()
        text = json.dumps({"exit_code": code, "output": out}, indent=1, allow_nan=True)
        (DATA / f"{name}.json").write_text(text + "\n")
        print(f"recorded {name} (exit {code})", file=sys.stderr)
    shutil.rmtree(tmp)


if __name__ == "__main__":
    _record()
