"""Chunked ensemble runs: agreement with `simulate`, chunking invariance, per-chunk files,
resume after a killed run, failed samples, the `mc` command."""

import json
import os
import signal
import subprocess
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

import jaxflight as jf
from jaxflight._case import table1_text
from jaxflight._ensemble import mc_cli
from jaxflight._ensemble.driver import make_job, run_directory, run_ensemble
from jaxflight._ensemble.engine import EnsembleSettings, run_chunk
from jaxflight._ensemble.sampling import apply_samples, draw

from .ensemble_helpers import CASE_TEXT, DISPERSION, PER_SAMPLE, SETTINGS, STUDY

CLI_FLAGS = ["--method", "rk4-phasor", "--dt", "0.004", "--fixed-step", "--no-progress"]


@pytest.fixture(scope="module")
def case():
    return jf.parse_case(CASE_TEXT, source="test-case")


@pytest.fixture(scope="module")
def case_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("case") / "case.toml"
    path.write_text(CASE_TEXT)
    return path


@pytest.fixture(scope="module")
def run3(case):
    """13 samples in chunks of 3 (the last one padded)."""
    return run_ensemble(case, **STUDY)


def assert_same(a: xr.Dataset, b: xr.Dataset, names=PER_SAMPLE):
    for name in names:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    np.testing.assert_array_equal(a["sample"].values, b["sample"].values)


def test_dataset_layout(run3):
    ds = run3
    assert ds.sizes["sample"] == 13
    assert list(ds["sample"].values) == list(range(13))
    for name in PER_SAMPLE:
        assert name in ds, name
    assert ds["lock_in"].dtype == bool
    assert ds["max_total_aoa"].attrs["units"] == "rad"
    assert ds["final_roll_rate"].attrs["units"] == "rad/s"
    assert ds["k1"].attrs["units"] == "rad"
    assert "[dispersion]" in ds.attrs["case"]
    assert jf.parse_case(ds.attrs["case"]).dispersion["k1"]["high"] == 0.4
    for key in ("jaxflight_version", "jax_version", "diffrax_version"):
        assert ds.attrs[key]
    assert set(np.unique(ds["result"].values)) <= {0, 1}


def test_ensemble_matches_simulate(case, run3):
    """Sample by sample, the engine agrees with one adaptive `simulate` of that sample."""
    ds = run3
    model = jf.CoupledYawRoll()
    checked = 0
    for i in range(0, 13, 3):
        data = {t: dict(v) for t, v in case.data.items() if t != "dispersion"}
        data["aero"]["Cl0"] = float(ds["Cl0"][i])
        data["initial"]["k1"] = float(ds["k1"][i])
        data["initial"]["theta1"] = float(ds["theta1"][i])
        one = jf.parse_case(data)
        # The engine's step points: equal arclength steps (equal times here, C_D = 0).
        ts = np.linspace(0.0, 2.0, SETTINGS.num_steps + 1)
        sol = jf.simulate(
            model, one.config, one.initial, duration=2.0, ts=ts, rtol=1e-10, atol=1e-12
        )
        assert int(sol.result) == int(ds["result"][i])
        if int(sol.result) != 0:
            np.testing.assert_allclose(float(sol.stop_time), float(ds["stop_time"][i]), atol=8e-3)
            continue
        checked += 1
        np.testing.assert_allclose(
            float(jnp.max(sol.total_aoa)), float(ds["max_total_aoa"][i]), rtol=1e-5
        )
        np.testing.assert_allclose(
            float(sol.roll_rate[-1]), float(ds["final_roll_rate"][i]), rtol=1e-5
        )
        xi = complex(ds["final_beta"][i]) + 1j * float(ds["final_alpha"][i])
        np.testing.assert_allclose(abs(complex(sol.xi[-1]) - xi), 0.0, atol=1e-5)
    assert checked >= 2


def test_chunking_invariance(case, run3):
    ds4 = run_ensemble(case, n_samples=13, seed=7, chunk_size=4, settings=SETTINGS)
    assert_same(run3, ds4)
    # A prefix of a longer run is the shorter run.
    ds_long = run_ensemble(case, n_samples=15, seed=7, chunk_size=3, settings=SETTINGS)
    assert_same(run3, ds_long.isel(sample=slice(0, 13)))


def test_per_chunk_files_and_merge(case, run3, tmp_path):
    out = tmp_path / "results.nc"
    report = {}
    ds = run_ensemble(
        case,
        **STUDY,
        out=out,
        keep_chunks=True,
        report=report,
    )
    assert_same(run3, ds)
    run_dir = run_directory(out)
    files = sorted(p.name for p in run_dir.glob("chunk_*.nc"))
    assert files == [f"chunk_{i:06d}.nc" for i in range(5)]
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert sorted(manifest["completed"], key=int) == [str(i) for i in range(5)]
    assert manifest["job"]["n_samples"] == 13
    assert report["computed"] == list(range(5)) and report["skipped"] == []
    ds.close()
    # Without --resume an existing run directory is refused; with it, nothing is recomputed.
    with pytest.raises(FileExistsError, match="resume"):
        run_ensemble(case, **STUDY, out=out)
    report = {}
    again = run_ensemble(
        case,
        **STUDY,
        out=out,
        resume=True,
        report=report,
    )
    assert report["computed"] == [] and report["skipped"] == list(range(5))
    assert_same(run3, again)
    again.close()
    assert not run_dir.exists()
    # Partly finished run directory (chunks 1 and 3 missing): only those are computed.
    ds = run_ensemble(case, **STUDY, out=out, keep_chunks=True)
    ds.close()
    out.unlink()
    for i in (1, 3):
        (run_dir / f"chunk_{i:06d}.nc").unlink()
    report = {}
    partial = run_ensemble(
        case,
        **STUDY,
        out=out,
        resume=True,
        report=report,
    )
    assert report["computed"] == [1, 3] and report["skipped"] == [0, 2, 4]
    assert_same(run3, partial)
    partial.close()
    # A different study cannot resume this directory.
    run_dir.mkdir()
    (run_dir / "manifest.json").write_text(json.dumps({"fingerprint": "other", "job": {}}))
    with pytest.raises(ValueError, match="different study"):
        run_ensemble(
            case, n_samples=13, seed=8, chunk_size=3, settings=SETTINGS, out=out, resume=True
        )


@pytest.mark.slow
def test_resume_after_kill_equals_uninterrupted(case, case_file, tmp_path):
    """Kill `jaxflight mc` once its first chunk file appears, resume, compare exactly."""
    out = tmp_path / "killed.nc"
    run_dir = run_directory(out)
    n, chunk = 160, 4
    cmd = [
        sys.executable,
        "-m",
        "jaxflight._ensemble.mc_cli",
        str(case_file),
        "--samples",
        str(n),
        "--seed",
        "5",
        "--out",
        str(out),
        "--chunk",
        str(chunk),
        *CLI_FLAGS,
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=dict(os.environ)
    )
    try:
        deadline = time.monotonic() + 240
        while not (run_dir / "chunk_000000.nc").exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no chunk file appeared"
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    done = sorted(run_dir.glob("chunk_*.nc"))
    assert 0 < len(done) < n // chunk, f"{len(done)} chunks were finished at the kill"
    assert not out.exists()
    report = {}
    resumed = run_ensemble(
        case,
        n_samples=n,
        seed=5,
        chunk_size=chunk,
        settings=SETTINGS,
        out=out,
        resume=True,
        report=report,
    )
    assert len(report["skipped"]) == len(done) and len(report["computed"]) == n // chunk - len(done)
    full = run_ensemble(case, n_samples=n, seed=5, chunk_size=chunk, settings=SETTINGS)
    assert_same(full, resumed)
    assert resumed.attrs["case"] == full.attrs["case"]
    resumed.close()


BAD_CASE = CASE_TEXT.replace(
    DISPERSION, '\n[dispersion]\nIx = {dist = "uniform", low = 1e-4, high = 5e-3}\n'
)


def test_failed_samples_flagged_counted_and_isolated(tmp_path, capsys):
    """Unstable parameters (tiny Ix: the fixed RK4 step is outside the method's stability
    region for the roll-damping mode) cannot be integrated (`solver_failed`); the samples
    are kept, flagged, counted and listed, exit status 3, and the other samples' results
    are bitwise those they have without them. (NaN states: test_ensemble_engine.)"""
    case_file = tmp_path / "bad.toml"
    case_file.write_text(BAD_CASE)
    out = tmp_path / "bad.nc"
    rc = mc_cli.main(
        [str(case_file), "--samples", "16", "--seed", "0", "--out", str(out), *CLI_FLAGS]
    )
    text = capsys.readouterr().out
    ds = xr.load_dataset(out)
    codes = ds["result"].values
    bad = np.flatnonzero(codes == jf.RESULTS.code("solver_failed"))
    assert bad.size >= 1 and np.sum(codes == 0) >= 8
    assert rc == 3
    assert "FAILED samples" in text and f"solver_failed {bad.size}" in text
    assert ", ".join(map(str, bad)) in text
    assert np.all(np.isfinite(ds["final_roll_rate"].values[codes == 0]))
    # Isolation: replace the failing samples' inputs by a benign value and rerun the chunk.
    case = jf.parse_case(BAD_CASE)
    job = make_job(case, n_samples=16, seed=0, chunk_size=16, settings=SETTINGS)
    assert job.n_chunks == 1
    disp = jf._ensemble.dispersion.Dispersion.from_table(case.dispersion)
    x = draw(disp, 0, jnp.arange(16))
    np.testing.assert_array_equal(np.asarray(x["Ix"]), ds["Ix"].values)
    model = jf.CoupledYawRoll()
    with_bad = run_chunk(model, *apply_samples(case, x), SETTINGS)
    fixed = {"Ix": x["Ix"].at[bad].set(2.7)}
    without = run_chunk(model, *apply_samples(case, fixed), SETTINGS)
    good = np.setdiff1d(np.arange(16), bad)
    for name in ("max_total_aoa", "final_roll_rate", "final_xi", "result", "stop_time", "lock_in"):
        np.testing.assert_array_equal(
            np.asarray(getattr(with_bad, name))[good], np.asarray(getattr(without, name))[good]
        )
    # Same numbers as the driver's run (a separately compiled program: equal to rounding).
    ok = codes == 0
    np.testing.assert_allclose(
        np.asarray(with_bad.max_total_aoa)[ok], ds["max_total_aoa"].values[ok], rtol=1e-12
    )
    assert np.all(np.asarray(without.result)[bad] == 0)


def test_cli_summary_and_errors(case_file, tmp_path, capsys):
    out = tmp_path / "cli.nc"
    rc = mc_cli.main(
        [
            str(case_file),
            "--samples",
            "13",
            "--seed",
            "7",
            "--out",
            str(out),
            "--chunk",
            "3",
            "--json",
            *CLI_FLAGS,
        ]
    )
    assert rc == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_samples"] == 13 and sum(info["counts"].values()) == 13
    assert (
        0
        <= info["p_diverged"]["low"]
        <= info["p_diverged"]["estimate"]
        <= info["p_diverged"]["high"]
    )
    ds = xr.load_dataset(out)
    assert ds.sizes["sample"] == 13 and "case" in ds.attrs
    assert mc_cli.main([str(case_file), "--samples", "0", "--seed", "1", "--out", str(out)]) == 2
    assert "n_samples" in capsys.readouterr().err
    nodisp = tmp_path / "nodisp.toml"
    nodisp.write_text(table1_text())
    assert mc_cli.main([str(nodisp), "--samples", "4", "--seed", "1", "--out", str(out)]) == 2
    assert "[dispersion]" in capsys.readouterr().err


def test_job_validation(case):
    with pytest.raises(ValueError, match="n_samples"):
        make_job(case, n_samples=0, seed=1, settings=SETTINGS)
    with pytest.raises(ValueError, match="chunk_size"):
        make_job(case, n_samples=4, seed=1, chunk_size=0, settings=SETTINGS)
    with pytest.raises(ValueError, match="model"):
        make_job(case, n_samples=4, seed=1, model="nope", settings=SETTINGS)
    with pytest.raises(ValueError, match="seed"):
        make_job(case, n_samples=4, seed=-3, settings=SETTINGS)
    job = make_job(case, n_samples=10, seed=1, chunk_size=4, settings=SETTINGS)
    assert job.n_chunks == 3 and job.chunk_range(2) == (8, 10)


@pytest.mark.slow
def test_histories_written_and_merged(case, tmp_path):
    settings = EnsembleSettings(
        duration=2.0, lock_in_window=0.5, method="rk4-phasor", dt=4e-3, history_every=50
    )
    out = tmp_path / "hist.nc"
    ds = run_ensemble(case, n_samples=5, seed=1, chunk_size=3, settings=settings, out=out)
    n_hist = settings.num_segments + 1
    assert ds["history_alpha"].shape == (5, n_hist)
    np.testing.assert_allclose(ds["history_time"].values[0, :3], [0.0, 0.2, 0.4], atol=1e-12)
    mem = run_ensemble(case, n_samples=5, seed=1, chunk_size=3, settings=settings)
    for name in ("history_time", "history_alpha", "history_beta", "history_roll_rate"):
        np.testing.assert_array_equal(ds[name].values, mem[name].values)
    # The last history point is the final state.
    ok = ds["result"].values == 0
    np.testing.assert_array_equal(ds["history_alpha"].values[ok, -1], ds["final_alpha"].values[ok])
    ds.close()
