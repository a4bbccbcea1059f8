"""Start-up cost of a command: the case set-up as few compiled programs, the whole API not
imported by a run, and a model's vector field traced once per solve — each without changing
a result.

A command's start is dominated by JAX's per-program overhead: every eager operation is one
program (compiled, or looked up in the persistent cache, ~10 ms each), and tracing a 6-DOF
vector field takes ~0.1 s each time a solver traces it.
"""

import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxflight as jf
from jaxflight._case import load_case
from jaxflight._jit import traced_once
from jaxflight._models import modified_point_mass as mpm, point_mass, reentry, six_dof

REPO = Path(__file__).resolve().parents[1]

_SETUP_COUNT = """
import sys, jax
jax.config.update("jax_enable_x64", True)
programs = []
jax.monitoring.register_event_duration_secs_listener(
    lambda name, dur, **kw: programs.append(1)
    if name == "/jax/core/compile/backend_compile_duration" else None
)
import jaxflight._simulate as S
from jaxflight._case import load_case
from jaxflight._jit import traced_once

class Stop(Exception):
    pass

def stop(*args, **kwargs):
    raise Stop

S._solve = stop  # count the set-up only, not the solve itself
try:
    load_case("table1").simulate()
except Stop:
    pass
heavy = [m for m in ("xarray", "scipy.optimize", "pandas") if m in sys.modules]
print(len(programs), ",".join(heavy) or "-")
"""


def test_case_setup_compiles_few_programs():
    # A command's start-up: every eager JAX operation is one program, compiled or looked up
    # in the cache (~10 ms each); reading the default case and setting up its run were 63
    # of them and ~1 s of imports of the whole API (xarray, scipy) before `eager_jit`.
    env = {**os.environ, "PYTHONPATH": str(REPO), "JAX_ENABLE_COMPILATION_CACHE": "false"}
    out = subprocess.run(
        [sys.executable, "-c", _SETUP_COUNT], capture_output=True, text=True, env=env, check=True
    ).stdout.split()
    assert int(out[0]) <= 16, out
    assert out[1] == "-", f"simulate imported {out[1]}"


def test_eager_jit_is_the_plain_function_under_a_trace():
    # Inside a caller's jit the set-up must be inlined, not a nested program: XLA fuses
    # across a nested call differently, which changed recorded ensemble outputs in the
    # last bits. Outside any trace, one program with the same bits as op-by-op evaluation.
    case = load_case("table1")
    config, initial = case.config, case.initial
    model = jf.MODELS[case.run.model]()

    def setup(cfg):
        params = model.parameters(cfg)
        return params, model.init(params, initial)

    eqns = jax.make_jaxpr(lambda: setup(config))().eqns
    assert not [e for e in eqns if e.primitive.name in ("pjit", "jit")], [
        e.params.get("name") for e in eqns if "name" in e.params
    ]
    compiled = setup(config)
    with jax.disable_jit():
        op_by_op = setup(config)
    for a, b in zip(jax.tree.leaves(compiled), jax.tree.leaves(op_by_op)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def _count_rhs_traces(monkeypatch, module, program_name, rhs):
    calls = []

    def counting(t, y, params):
        calls.append(1)
        return rhs(t, y, params)

    monkeypatch.setattr(module, program_name, traced_once(counting))
    return calls


@pytest.mark.parametrize(
    "name, module, program, rhs",
    [
        ("point_mass_105mm", point_mass, "_point_mass_rhs_program", point_mass.point_mass_rhs),
        ("mccoy_308_6dof", six_dof, "_six_dof_rhs_program", six_dof.six_dof_rhs),
    ],
)
def test_vector_field_traced_once_per_solve(monkeypatch, name, module, program, rhs):
    # Tracing only (no compilation): the solver uses the vector field ~11 times (step, error
    # estimate, events, dense output, the solution's rates); as a nested program its body
    # runs in Python once.
    calls = _count_rhs_traces(monkeypatch, module, program, rhs)
    case = load_case(name)
    jax.eval_shape(lambda: case.simulate(duration=0.5))
    assert len(calls) == 1, len(calls)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, module, program, rhs",
    [
        ("point_mass_105mm", point_mass, "_point_mass_rhs_program", point_mass.point_mass_rhs),
        ("m1_105mm_mpm", mpm, "_modified_point_mass_rhs_program", mpm.modified_point_mass_rhs),
        ("m1_105mm", six_dof, "_six_dof_rhs_program", six_dof.six_dof_rhs),
        ("reentry_fig1", reentry, "_reentry_rhs_program", reentry.reentry_rhs),
    ],
)
def test_vector_field_program_is_bitwise_neutral(monkeypatch, name, module, program, rhs):
    # XLA inlines the nested program: the solve is bitwise the one of the plain function.
    case = load_case(name)
    nested = case.simulate(duration=3.0)
    monkeypatch.setattr(module, program, rhs)
    plain = case.simulate(duration=3.0)
    for a, b in zip(jax.tree.leaves(nested), jax.tree.leaves(plain), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_command_process_collects_rarely_and_freezes_at_exit(monkeypatch):
    """`entry` (the `jaxflight` command and `python -m jaxflight`) runs `main` with the
    start-up thresholds, passes its exit status on, and freezes what is alive before the
    interpreter's shutdown; `main` itself leaves the collector alone."""
    import gc

    from jaxflight import _cli

    seen = {}

    def fake_main(argv=None):
        seen["thresholds"] = gc.get_threshold()
        seen["frozen"] = gc.get_freeze_count()
        return 3

    before = gc.get_threshold()
    monkeypatch.setattr(_cli, "main", fake_main)
    try:
        with pytest.raises(SystemExit) as stop:
            _cli.entry()
        assert stop.value.code == 3
        assert seen["thresholds"] == _cli._GC_THRESHOLDS != before
        assert seen["frozen"] == 0 and gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
        gc.set_threshold(*before)


@pytest.mark.slow  # a cold compile of the table1 solve in a new process (~10 s)
def test_command_process_writes_complete_files(tmp_path):
    """A file written by `python -m jaxflight` is complete after the frozen shutdown."""
    out = tmp_path / "run.nc"
    env = {**os.environ, "PYTHONPATH": str(REPO), "JAXFLIGHT_CACHE_DIR": str(tmp_path / "c")}
    case = tmp_path / "short.toml"
    text = (REPO / "jaxflight" / "cases" / "table1.toml").read_text()
    case.write_text(text.replace("duration = 30.0", "duration = 0.5"))
    subprocess.run(
        [sys.executable, "-m", "jaxflight", "simulate", str(case), "--out", str(out)],
        env=env,
        check=True,
        capture_output=True,
    )
    import xarray as xr

    with xr.open_dataset(out) as ds:
        assert ds.sizes["time"] == 101 and np.all(np.isfinite(ds["total_aoa"].values))
