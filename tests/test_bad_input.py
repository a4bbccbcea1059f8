"""Bad input: every class is refused with a one-line message naming the file, key or option
and the fix (or warned about), never silently accepted and never a traceback.

Most checks happen before compiling; the resume checks share one tiny study.
"""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import jaxflight as jf
from jaxflight._case import CaseError, load_case, parse_case, table1_text
from jaxflight._cli import main, precheck_case
from jaxflight._ensemble.dispersion import DispersionError, TruncatedNormal, Uniform
from jaxflight._files import OutputPathError, atomic_output, check_output_path, default_mode
from jaxflight._fit.data import ObservationError, plausibility_warnings, read_observations

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def case_file(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(table1_text().replace("duration = 30.0", "duration = 1.0"))
    return path


def _run_main(argv, capsys):
    rc = main(argv)
    err = capsys.readouterr().err
    return rc, err


# --- start-up ------------------------------------------------------------------------------


@pytest.mark.parametrize("flag", ["--help", "--version"])
def test_help_and_version_import_no_jax(flag):
    code = (
        "import sys\nfrom jaxflight._cli import main\ntry:\n"
        f"    main([{flag!r}])\nexcept SystemExit:\n    pass\n"
        "print('JAX' if 'jax' in sys.modules else 'NOJAX')"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    ).stdout
    assert out.strip().endswith("NOJAX")


def test_cache_dir_follows_xdg(monkeypatch, tmp_path):
    from jaxflight._cli import cache_dir

    monkeypatch.delenv("JAXFLIGHT_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "jaxflight" / "jax"


# --- output paths: checked before computing --------------------------------------------


@pytest.mark.parametrize(
    "out, needle",
    [
        ("x.txt", "unknown file type '.txt'"),
        ("missing_dir/x.nc", "does not exist"),
        ("a_file.txt/x.csv", "is a file, not a directory"),
        ("a_dir", "is a directory"),
    ],
)
def test_simulate_out_prechecked(tmp_path, case_file, capsys, monkeypatch, out, needle):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file.txt").write_text("x")
    (tmp_path / "a_dir").mkdir()
    # A case that would fail if it were loaded proves the check comes first.
    rc, err = _run_main(["simulate", "nonexistent.toml", "--out", out], capsys)
    assert rc == 2
    assert err.startswith("jaxflight simulate: error: --out") and needle in err
    assert err.count("\n") == 1


def test_plot_and_report_under_a_file(tmp_path, capsys):
    f = tmp_path / "f.txt"
    f.write_text("x")
    rc, err = _run_main(["simulate", "--plot", str(f / "p.png")], capsys)
    assert rc == 2 and "--plot" in err and "is a file" in err
    rc, err = _run_main(["fit", "nonexistent.csv", "--report", str(f / "rep")], capsys)
    assert rc == 2 and "--report" in err and "is a file" in err
    rc, err = _run_main(["fit", "nonexistent.csv", "--report", str(f)], capsys)
    assert rc == 2 and "--report" in err and "give a directory" in err


def test_unwritable_directory(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes everywhere")
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    with pytest.raises(OutputPathError, match="not writable"):
        check_output_path(d / "x.nc", what="--out")


def test_symlink_replaced_not_followed_and_mode(tmp_path):
    target = tmp_path / "target.csv"
    target.write_text("precious\n")
    link = tmp_path / "out.csv"
    link.symlink_to(target)
    with atomic_output(link) as tmp:
        tmp.write_text("new\n")
    assert not link.is_symlink() and link.read_text() == "new\n"
    assert target.read_text() == "precious\n"
    assert (link.stat().st_mode & 0o777) == default_mode()


def test_full_disk_leaves_destination_untouched(tmp_path):
    dest = tmp_path / "h.csv"
    dest.write_text("old\n")
    with pytest.raises(OSError, match="No space"):
        with atomic_output(dest) as tmp:
            tmp.write_text("partial")
            raise OSError(28, "No space left on device", str(tmp))
    assert dest.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.csv"]


def test_os_errors_become_one_line(tmp_path, capsys, monkeypatch):
    import jaxflight._cli as cli

    def boom(args):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x.nc"))

    monkeypatch.setattr(cli, "_run_simulate", boom)
    rc, err = _run_main(["simulate"], capsys)
    assert rc == 2 and "Permission denied" in err and "x.nc" in err and err.count("\n") == 1
    monkeypatch.setenv("JAXFLIGHT_DEBUG", "1")
    with pytest.raises(PermissionError):
        main(["simulate"])


# --- case files ------------------------------------------------------------------------------


def test_case_file_bytes(tmp_path):
    text = table1_text()
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_case(bom).config == jf.table1().config
    lines = text.encode().split(b"\n")
    lines[3] += b" # caf\xe9"  # Latin-1 bytes in a comment on line 4
    latin = tmp_path / "latin1.toml"
    latin.write_bytes(b"\n".join(lines))
    with pytest.raises(CaseError, match=r"latin1\.toml:4:\d+: byte 0xe9 is not UTF-8"):
        load_case(latin)
    with pytest.raises(CaseError, match="is a directory"):
        load_case(tmp_path)


@pytest.mark.parametrize("key", ["model", "solver"])
def test_list_valued_run_keys(key):
    if key == "model":
        text = table1_text().replace('model = "coupled"', 'model = ["coupled"]')
    else:
        text = table1_text().replace("[run]", '[run]\nsolver = ["tsit5"]')
    with pytest.raises(CaseError, match=rf"\[run\] {key}: unknown {key}"):
        parse_case(text)


@pytest.mark.parametrize(
    "table, part",
    [
        ("{mach = 0.5, values = [0.2]}", "mach"),
        ("{mach = [0.2, 0.5], values = true}", "values"),
        ("{mach = [0.2, 0.5], aoa = 0.1, values = [[0.2], [0.2]]}", "aoa"),
    ],
)
def test_table_parts_must_be_lists(table, part):
    # Found by fuzzing: a scalar where a table's list belongs was a TypeError traceback.
    text = table1_text().replace("Cl0 = 0.20", f"Cl0 = {table}")
    with pytest.raises(CaseError, match=rf"\[aero\] Cl0\.{part}: must be a list of numbers"):
        parse_case(text)


CASES = Path(jf.__file__).parent / "cases"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["stability", "m1_105mm"], "model 'six_dof': use `jaxflight trajectory`"),
        (["stability", "reentry_fig1"], "model 'reentry': use `jaxflight simulate`"),
        (["stability", "circular_cubic"], "use `jaxflight circular`"),
        (
            ["resonance-map", "point_mass_105mm", "--k1", "0.1:0.2:2", "--gamma0", "2"],
            "model 'point_mass': use `jaxflight trajectory`",
        ),
        (
            ["mc", "m1_105mm", "--samples", "4", "--seed", "1", "--out", "{tmp}/x.nc"],
            'muzzle_velocity = {dist = "normal", mean = 493',
        ),
        (
            ["mc", "circular_cubic", "--samples", "4", "--seed", "1", "--out", "{tmp}/x.nc"],
            "model 'murphy_cubic' takes no [dispersion] table",
        ),
    ],
)
def test_command_on_a_case_of_another_kind(argv, needle, capsys, tmp_path):
    # Found by running every command on every shipped case: `stability` and
    # `resonance-map` on a non-yaw-roll case were AttributeError tracebacks.
    argv = [str(CASES / f"{a}.toml") if (CASES / f"{a}.toml").exists() else a for a in argv]
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, err = _run_main(argv, capsys)
    assert rc == 2 and needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_empty_output_path(capsys):
    rc, err = _run_main(["simulate", "--out", ""], capsys)
    assert rc == 2 and "--out is an empty path" in err


@pytest.mark.parametrize(
    "noise, needle",
    [("1e30", "--noise yaw: '1e30' is 1e+30 deg"), ("0.1,200", "--noise roll angle: '200'")],
)
def test_synth_noise_beyond_any_angle(noise, needle, capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(
            [
                "synth",
                str(CASES / "table1.toml"),
                "--out",
                str(tmp_path / "s.csv"),
                "--noise",
                noise,
            ]
        )
    err = capsys.readouterr().err
    assert needle in err and "not a measurement sigma" in err


@pytest.mark.slow
def test_aim_shorter_than_the_lowest_scan_shot(capsys):
    rc, err = _run_main(["aim", str(CASES / "point_mass_105mm.toml"), "--range", "0.5"], capsys)
    assert rc == 2 and "the range is shorter than that at 1 deg" in err
    assert "maximum range" not in err


def _case_with_run(extra: str):
    return parse_case(table1_text().replace("[run]", "[run]\n" + extra))


def test_rtol_rejected_or_warned(capsys, tmp_path):
    with pytest.raises(CaseError, match=r"\[run\] rtol = 1 .*1e-8"):
        precheck_case(_case_with_run("rtol = 1.0"))
    warnings = precheck_case(_case_with_run("rtol = 1e-2"))
    assert any("[run] rtol = 0.01 is loose" in w for w in warnings)
    assert precheck_case(jf.table1()) == []


def test_save_grid_too_large(tmp_path, capsys):
    text = table1_text().replace("duration = 30.0", "duration = 1e7")
    path = tmp_path / "long.toml"
    path.write_text(text)
    rc, err = _run_main(["simulate", str(path)], capsys)
    assert rc == 2
    assert "duration = 1e+07 s" in err and "save_interval" in err and "GiB" in err


def test_mach_outside_table_warns():
    text = table1_text().replace("Cl0 = 0.20", "Cl0 = {mach = [0.2, 0.5], values = [0.1, 0.2]}")
    case = parse_case(text)
    mach = float(case.config.flight.speed / case.config.flight.sound_speed)
    (w,) = [w for w in precheck_case(case) if "Cl0" in w]
    assert f"Mach {mach:.3g}" in w and "0.2" in w and "held" in w


def test_flight_condition_plausibility_warns():
    fast = parse_case(table1_text().replace("mach = 0.78", "mach = 9.0"))
    assert any("[flight] Mach 9 is hypersonic" in w for w in precheck_case(fast))
    slow = parse_case(
        table1_text()
        .replace("mach = 0.78", "speed = 0.5")
        .replace("altitude = 6000.0", "density = 1.2")
    )
    assert any("[flight] speed = 0.5 m/s" in w for w in precheck_case(slow))


# --- dispersions -----------------------------------------------------------------------------


def _draws(dist, n=4000):
    import jax

    keys = jax.random.split(jax.random.key(3), n)
    return np.asarray(jax.vmap(lambda k: dist.sample(k, np.float64))(keys))


@pytest.mark.parametrize(
    "low, high", [(8.0, 9.0), (12.0, math.inf), (-math.inf, -10.0), (-1.0, math.inf)]
)
def test_truncnormal_tails(low, high):
    mean, std = 1.0, 0.5
    x = _draws(TruncatedNormal(mean, std, mean + std * low, mean + std * high))
    ref = stats.truncnorm(low, high, loc=mean, scale=std)
    assert np.all(np.isfinite(x))
    assert np.all((x >= mean + std * low) & (x <= mean + std * high))
    assert stats.kstest(x, ref.cdf).pvalue > 1e-3
    assert abs(x.std() / ref.std() - 1) < 0.1


def test_bad_distributions():
    with pytest.raises(DispersionError, match="finite low and high"):
        Uniform(0.0, math.inf)
    with pytest.raises(DispersionError, match="40 std from the mean"):
        TruncatedNormal(0.0, 1.0, 40.0, 50.0)


# --- Monte Carlo run directories ---------------------------------------------------------

_MC_CASE = (
    table1_text().replace("duration = 30.0", "duration = 0.2")
    + '\n[dispersion]\nk1 = {dist = "uniform", low = 0.02, high = 0.2}\n'
)


def _settings():
    from jaxflight._ensemble.engine import EnsembleSettings

    return EnsembleSettings(duration=0.2, lock_in_window=0.05, method="rk4-phasor", dt=4e-3)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A finished 4-sample study (seed 1) whose chunk files are kept."""
    from jaxflight._ensemble.driver import run_ensemble

    d = tmp_path_factory.mktemp("mc")
    case = parse_case(_MC_CASE)
    out = d / "seed1.nc"
    ds = run_ensemble(
        case, n_samples=4, seed=1, chunk_size=2, settings=_settings(), out=out, keep_chunks=True
    )
    ds.close()
    return case, out, out.with_name("seed1.chunks")


def _resume(case, out, seed=2):
    from jaxflight._ensemble.driver import run_ensemble

    return run_ensemble(
        case, n_samples=4, seed=seed, chunk_size=2, settings=_settings(), out=out, resume=True
    )


def _copy_run(study, tmp_path, name="seed2"):
    case, _, run_dir = study
    dest = tmp_path / f"{name}.chunks"
    shutil.copytree(run_dir, dest)
    return case, tmp_path / f"{name}.nc", dest


def test_resume_without_manifest_refuses_other_seed(study, tmp_path):
    from jaxflight._ensemble.driver import ResumeError

    case, out, run_dir = _copy_run(study, tmp_path)
    (run_dir / "manifest.json").unlink()
    with pytest.raises(ResumeError, match=r"chunk_000000\.nc.*another study.*seed 1.*seed 2"):
        _resume(case, out)
    assert not out.exists()


def test_chunk_from_other_seed_copied_in(study, tmp_path):
    from jaxflight._ensemble.driver import ResumeError, make_job

    case, out, run_dir = _copy_run(study, tmp_path)
    job2 = make_job(case, n_samples=4, seed=2, chunk_size=2, settings=_settings())
    (run_dir / "manifest.json").write_text(
        json.dumps({"format": 1, "fingerprint": job2.fingerprint, "completed": {}})
    )
    with pytest.raises(ResumeError, match="another study"):
        _resume(case, out)


@pytest.mark.parametrize("damage", ["truncate", "random", "edit"])
def test_damaged_chunk(study, tmp_path, damage):
    from jaxflight._ensemble.driver import ResumeError

    case, out, run_dir = _copy_run(study, tmp_path, name="seed1")
    chunk = run_dir / "chunk_000001.nc"
    raw = chunk.read_bytes()
    if damage == "truncate":
        chunk.write_bytes(raw[: len(raw) // 2])
        match = "unreadable or truncated"
    elif damage == "random":
        chunk.write_bytes(np.random.default_rng(0).bytes(len(raw)))
        match = "unreadable or truncated"
    else:
        import netCDF4

        with netCDF4.Dataset(chunk, "a") as nc:
            nc.variables["max_total_aoa"][0] = 0.5
        match = "fails its checksum"
    with pytest.raises(ResumeError, match=rf"chunk_000001\.nc.*{match}.*--resume"):
        _resume(case, out, seed=1)


@pytest.mark.parametrize("kind", ["list", "directory", "garbage"])
def test_bad_manifest(study, tmp_path, kind):
    from jaxflight._ensemble.driver import ResumeError

    case, out, run_dir = _copy_run(study, tmp_path, name="seed1")
    m = run_dir / "manifest.json"
    m.unlink()
    if kind == "list":
        m.write_text("[1, 2]")
    elif kind == "directory":
        m.mkdir()
    else:
        m.write_bytes(b"\x00\xff garbage")
    with pytest.raises(ResumeError, match=r"manifest\.json.*delete the run directory"):
        _resume(case, out, seed=1)


def test_symlinked_run_directory(study, tmp_path):
    from jaxflight._ensemble.driver import ResumeError

    case, _, run_dir = study
    (tmp_path / "seed1.chunks").symlink_to(run_dir, target_is_directory=True)
    with pytest.raises(ResumeError, match="symbolic link"):
        _resume(case, tmp_path / "seed1.nc", seed=1)
    assert run_dir.is_dir()


def test_resume_of_intact_copy_is_identical(study, tmp_path):
    import xarray as xr

    case, out1, run_dir = _copy_run(study, tmp_path, name="seed1")
    (run_dir / "chunk_000001.nc").unlink()
    with _resume(case, tmp_path / "seed1.nc", seed=1) as resumed, xr.open_dataset(study[1]) as ref:
        for name in ("k1", "max_total_aoa", "final_state", "result"):
            np.testing.assert_array_equal(resumed[name].values, ref[name].values)
        assert list(ref["state"].values)[:2] == ["Re_xi", "Im_xi"]
        assert ref.attrs["Conventions"] == "CF-1.10" and "data_sha256" not in ref.attrs


def test_samples_limit(capsys, tmp_path):
    path = tmp_path / "mc.toml"
    path.write_text(_MC_CASE)
    rc, err = _run_main(
        [
            "mc",
            str(path),
            "--samples",
            "4294967296",
            "--seed",
            "0",
            "--out",
            str(tmp_path / "r.nc"),
        ],
        capsys,
    )
    assert rc == 2 and "--samples" in err and "2**31" in err


# --- observation files -----------------------------------------------------------------------


def test_garbage_netcdf_for_fit(tmp_path, capsys):
    bad = tmp_path / "obs.nc"
    bad.write_bytes(b"this is not netCDF" * 10)
    with pytest.raises(ObservationError, match=r"obs\.nc: not a readable netCDF file"):
        read_observations(bad)


def test_guess_names_the_option(tmp_path, capsys):
    rc, err = _run_main(["fit", "x.csv", "--guess", "Cma=abc"], capsys)
    assert rc == 2 and "--guess Cma: not a number: 'abc'" in err


def _simulate_style_csv(path, t, alpha, beta, roll, unit="rad"):
    f = 180 / math.pi if unit == "deg" else 1.0
    cols = {
        "time[s]": t,
        f"beta[{unit}]": beta * f,
        f"alpha[{unit}]": alpha * f,
        "beta_rate[rad/s]": np.gradient(beta, t),
        "alpha_rate[rad/s]": np.gradient(alpha, t),
        "total_aoa[rad]": np.hypot(alpha, beta),
        f"roll_angle[{unit}]": roll * f,
        "roll_rate[rad/s]": np.gradient(roll, t),
    }
    lines = [",".join(cols)] + [
        ",".join(repr(float(c[i])) for c in cols.values()) for i in range(t.size)
    ]
    path.write_text("\n".join(lines) + "\n")


def test_fit_reads_what_simulate_writes(tmp_path):
    t = np.linspace(0, 1, 51)
    alpha, beta, roll = 0.1 * np.sin(9 * t), 0.1 * np.cos(9 * t), 3.0 * t
    _simulate_style_csv(tmp_path / "rad.csv", t, alpha, beta, roll)
    _simulate_style_csv(tmp_path / "deg.csv", t, alpha, beta, roll, unit="deg")
    for name in ("rad.csv", "deg.csv"):
        (f,) = read_observations(tmp_path / name).flights
        np.testing.assert_allclose(f.values["alpha"], alpha, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(f.values["roll_angle"], roll, rtol=1e-12)
        np.testing.assert_allclose(f.values["roll_rate"], np.gradient(roll, t), rtol=1e-12)
    # Old headers without units still read.
    old = tmp_path / "old.csv"
    old.write_text("time,alpha\n0,0.1\n0.1,0.2\n")
    (f,) = read_observations(old).flights
    np.testing.assert_array_equal(f.values["alpha"], [0.1, 0.2])
    bad = tmp_path / "bad.csv"
    bad.write_text("time[s],alpha[m]\n0,0.1\n0.1,0.2\n")
    with pytest.raises(ObservationError, match=r"alpha\[m\].*alpha\[rad\] or alpha\[deg\]"):
        read_observations(bad)


def test_angles_in_degrees_detected(tmp_path):
    t = np.linspace(0, 1, 51)
    alpha, beta, roll = 0.1 * np.sin(9 * t), 0.1 * np.cos(9 * t), 3.0 * t
    deg = 180 / math.pi
    _simulate_style_csv(tmp_path / "a.csv", t, alpha * deg, beta * deg, roll)
    with pytest.raises(ObservationError, match=r"alpha reaches 5\.7.*degrees.*alpha\[deg\]"):
        plausibility_warnings(read_observations(tmp_path / "a.csv"))
    _simulate_style_csv(tmp_path / "r.csv", t, alpha, beta, roll * deg)
    (w,) = plausibility_warnings(read_observations(tmp_path / "r.csv"))
    assert "roll_angle jumps" in w and "degrees" in w
    _simulate_style_csv(tmp_path / "ok.csv", t, alpha, beta, roll)
    assert plausibility_warnings(read_observations(tmp_path / "ok.csv")) == []


# --- summaries ---------------------------------------------------------------------------------


def _solution(valid, aoa, roll_rate, p_over_omega1, result, stop_time):
    n = len(valid)
    t = np.linspace(0.0, 1.0, n)
    xi = np.asarray(aoa, dtype=complex)
    fields = dict(
        time=t,
        arclength=t * 100,
        xi=xi,
        xi_rate=np.zeros(n, complex),
        roll_angle=np.zeros(n),
        roll_rate=np.asarray(roll_rate, float),
        p_over_omega1=np.asarray(p_over_omega1, float),
        valid=np.asarray(valid),
        result=np.asarray(result),
        stop_time=np.asarray(stop_time),
        state=np.zeros((n, 6)),
        stats={"num_steps": 10, "num_rejected_steps": 1},
        stop_state=np.zeros(6),
        stop_xi=xi[-1],
        stop_xi_rate=np.zeros((), complex),
        stop_roll_angle=np.zeros(()),
        stop_roll_rate=np.asarray(roll_rate, float)[-1],
    )
    as_jax = {k: v if k == "stats" else jnp.asarray(v) for k, v in fields.items()}
    return jf.FlightSolution(**as_jax)


def test_summary_reports_stop_state_and_no_nan():
    from jaxflight._output import summary

    # Diverged between the first and second save point: entries after hold the stop state.
    sol = _solution(
        valid=[True, False, False],
        aoa=[0.12, 1.0, 1.0],
        roll_rate=[0.0, 55.0, 55.0],
        p_over_omega1=[0.0, math.nan, math.nan],
        result=jf.RESULTS.code("diverged"),
        stop_time=0.3,
    )
    info = summary(sol)
    assert info["final_roll_rate"] == 55.0 and info["final_time"] == 0.3
    assert info["max_total_aoa_deg"] == pytest.approx(math.degrees(1.0))
    assert info["time_of_max_total_aoa"] == 0.3
    assert info["final_p_over_omega1"] is None
    assert "save_interval" in info["note"]
    text = json.dumps(info, allow_nan=False)
    assert info["units"]["final_roll_rate"] == "rad/s" and "NaN" not in text


@pytest.mark.slow
def test_fit_with_roll_in_degrees_fails_loudly(tmp_path, capsys):
    """Roll angles written in degrees under a rad header: the fit must not "converge"
    quietly; the roll jumps are reported and χ²/dof ≫ 1 gives exit status 1."""
    truth = tmp_path / "truth.toml"
    truth.write_text(table1_text())
    out = tmp_path / "obs.csv"
    argv = ["synth", str(truth), "--flights", "2", "--duration", "2", "--stations", "0.025s"]
    assert main([*argv, "--seed", "4", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    header = lines[0].split(",")
    j = header.index("roll_angle[rad]")
    k = header.index("sigma_roll_angle[rad]")
    rows = []
    for ln in lines[1:]:
        cells = ln.split(",")
        cells[j] = repr(math.degrees(float(cells[j])))
        rows.append(",".join(cells))
    out.write_text("\n".join([lines[0], *rows]) + "\n")
    assert k > j
    capsys.readouterr()
    rc = main(["fit", str(out), "--case", str(truth), "--free", "Cma,Cmgd2", "--json"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "roll_angle jumps" in err and "chi2/dof" in err and "not credible" in err
