"""`jaxflight mc` refuses silent modes before computing anything: an existing output file
(unless --overwrite/--resume), a zero step or history interval, implausible tolerances."""

import pytest

import jaxflight as jf
from jaxflight._ensemble import mc_cli

from .reference_flight import CASES


def _case(tmp_path, run_extra=""):
    text = (CASES / "resonance_mc.toml").read_text()
    if run_extra:
        text = text.replace("[run]\n", "[run]\n" + run_extra + "\n")
    path = tmp_path / "case.toml"
    path.write_text(text)
    jf.load_case(path)  # still a valid case file
    return str(path)


@pytest.mark.parametrize(
    "extra, run_extra, match",
    [
        (["--dt", "0"], "", "--dt must be a positive step"),
        (["--history-every", "0"], "", "--history-every must be a positive"),
        ([], "rtol = 1e-2", "rtol = 0.01 is too loose"),
        ([], "atol = 1e-4", "atol = 0.0001 rad is too loose"),
    ],
)
def test_bad_settings_rejected(tmp_path, capsys, extra, run_extra, match):
    case = _case(tmp_path, run_extra)
    out = tmp_path / "r.nc"
    args = [case, "--samples", "4", "--seed", "0", "--out", str(out), "--no-progress", *extra]
    assert mc_cli.main(args) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_existing_output_refused_unless_overwrite(tmp_path, capsys):
    case = _case(tmp_path)
    out = tmp_path / "r.nc"
    out.write_text("precious")
    args = [case, "--samples", "4", "--seed", "0", "--out", str(out), "--no-progress"]
    assert mc_cli.main(args) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--overwrite" in err
    assert out.read_text() == "precious"


@pytest.mark.slow
def test_summary_reports_tolerance_and_refinement(tmp_path, capsys):
    """The JSON summary carries the tolerances, the error-ratio quantiles (all ≤ 1 at
    default settings) and the counts; the netCDF file has the per-sample variables."""
    import json

    import xarray as xr

    case = _case(tmp_path)
    text = open(case).read().replace("duration = 20.0", "duration = 3.0")
    open(case, "w").write(text)
    out = tmp_path / "r.nc"
    args = [case, "--samples", "8", "--seed", "3", "--out", str(out), "--no-progress", "--json"]
    assert mc_cli.main(args) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["rtol"] == 1e-8 and info["atol"] == 1e-10
    q = info["error_ratio_quantiles"]
    assert 0 < q["0.5"] <= q["1.0"] <= 1.0
    assert info["samples_over_tolerance"] == 0
    ds = xr.load_dataset(out)
    assert info["samples_shorter_step"] == int((ds["step_level"] > 0).sum())
    assert info["samples_refined"] == int((ds["refinements"] > 0).sum())
    assert float(ds["error_ratio"].max()) == q["1.0"]


def test_backend_option_reaches_the_engine_settings(tmp_path):
    import argparse

    parser = argparse.ArgumentParser()
    mc_cli.add_parser(parser.add_subparsers())
    case = jf.load_case(_case(tmp_path))
    for backend in ("xla", "compiled", "auto"):
        args = parser.parse_args(
            ["mc", "x", "--samples", "4", "--seed", "0", "--out", "r.nc", "--backend", backend]
        )
        assert mc_cli._settings(case, args).backend == backend
    args = parser.parse_args(["mc", "x", "--samples", "4", "--seed", "0", "--out", "r.nc"])
    assert mc_cli._settings(case, args).backend == "auto"
    with pytest.raises(SystemExit):
        parser.parse_args(
            ["mc", "x", "--samples", "4", "--seed", "0", "--out", "r.nc", "--backend", "gpu"]
        )
