"""Compiled programs kept on disk between runs of a command (`_kept_programs`): a repeated
command loads its program instead of tracing it, with the same bits as `eqx.filter_jit`;
the key changes with everything that changes the program; a bad entry is rebuilt."""

import json
import os
import subprocess
import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflight import _kept_programs as kp

REPO = Path(__file__).resolve().parents[1]


class _Scaled(eqx.Module):
    factor: jax.Array
    name: str = eqx.field(static=True)
    power: int = eqx.field(static=True)


class _Out(eqx.Module):
    value: jax.Array
    label: str = eqx.field(static=True)
    count: int  # a non-array leaf of the output


def _program(m, x):
    return _Out(value=m.factor * x**m.power, label=m.name, count=m.power)


_kept = kp.kept_program(_program)


@pytest.fixture(autouse=True)
def _fresh(monkeypatch):
    # As a new process: nothing held in memory, nothing counted. This file's classes and
    # functions count as the package's own code (it is not in the source digest).
    monkeypatch.setattr(kp, "counts", {"loaded": 0, "stored": 0, "not_stored": 0})
    monkeypatch.setattr(kp, "_in_memory", {})
    monkeypatch.setattr(kp, "_KNOWN_CODE", (*kp._KNOWN_CODE, __name__.split(".")[0]))


@pytest.fixture
def kept_dir(tmp_path):
    kp.enable(tmp_path / "programs")
    yield tmp_path / "programs"
    kp.enable(None)


def _check(out, m, x):
    assert isinstance(out, _Out)
    assert (out.label, out.count) == (m.name, m.power)
    np.testing.assert_array_equal(
        np.asarray(out.value), np.asarray(m.factor) * np.asarray(x) ** m.power
    )


def test_stored_then_loaded_with_statics_and_non_array_leaves(kept_dir):
    m, x = _Scaled(jnp.asarray(2.0), "square", 2), jnp.arange(3.0)
    _check(_kept(m, x), m, x)
    assert kp.counts == {"loaded": 0, "stored": 1, "not_stored": 0}
    # New values of the same shapes: the same program, loaded.
    m2, x2 = _Scaled(jnp.asarray(-3.0), "square", 2), jnp.asarray([4.0, 5.0, 6.0])
    _check(_kept(m2, x2), m2, x2)  # held in memory since it was compiled
    assert kp.counts == {"loaded": 0, "stored": 1, "not_stored": 0}
    kp._in_memory.clear()  # as a new process: from the file
    _check(_kept(m2, x2), m2, x2)
    assert kp.counts["loaded"] == 1
    assert len(list(kept_dir.glob("*.pkl"))) == 1


@pytest.mark.parametrize(
    "change",
    [
        lambda m, x: (_Scaled(m.factor, "other name", m.power), x),  # a static string
        lambda m, x: (_Scaled(m.factor, m.name, 3), x),  # a static int
        lambda m, x: (m, jnp.arange(4.0)),  # a shape
        lambda m, x: (m, jnp.arange(3.0, dtype=jnp.float32)),  # a dtype
        lambda m, x: (_Scaled(jnp.asarray(2), m.name, m.power), x),  # int factor
    ],
)
def test_a_change_of_the_program_is_a_new_entry(kept_dir, change):
    m, x = _Scaled(jnp.asarray(2.0), "square", 2), jnp.arange(3.0)
    _kept(m, x)
    m2, x2 = change(m, x)
    _check(_kept(m2, x2), m2, x2)
    assert kp.counts == {"loaded": 0, "stored": 2, "not_stored": 0}


def test_settings_and_source_are_in_the_key(kept_dir, monkeypatch):
    m, x = _Scaled(jnp.asarray(2.0), "square", 2), jnp.arange(3.0)
    leaves, treedef = jax.tree.flatten(eqx.partition((m, x), eqx.is_array)[0])
    static = eqx.partition((m, x), eqx.is_array)[1]
    key = kp._key(_program, leaves, treedef, static)
    assert kp._key(_program, leaves, treedef, static) == key  # deterministic
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=true")
    assert kp._key(_program, leaves, treedef, static) != key
    monkeypatch.delenv("XLA_FLAGS")
    monkeypatch.setattr(kp, "_source_digest", lambda: b"edited source")
    assert kp._key(_program, leaves, treedef, static) != key


def test_code_outside_the_package_is_not_kept(kept_dir, monkeypatch):
    # A user's own model class or function: its edits would not change the key.
    m, x = _Scaled(jnp.asarray(2.0), "square", 2), jnp.arange(3.0)
    here = __name__.split(".")[0]
    known = kp._KNOWN_CODE
    monkeypatch.setattr(kp, "_KNOWN_CODE", tuple(c for c in known if c != here))
    _check(_kept(m, x), m, x)
    monkeypatch.setattr(kp, "_KNOWN_CODE", known)
    scale = jnp.asarray(3.0)

    def closure(x):  # the captured `scale` is not in the key
        return scale * x

    np.testing.assert_array_equal(kp.kept_program(closure)(x), 3.0 * np.arange(3.0))
    assert kp.counts == {"loaded": 0, "stored": 0, "not_stored": 0}
    assert not kept_dir.exists()


@pytest.mark.parametrize("damage", [b"", b"not a pickle", b"\x80\x04\x95garbage"])
def test_a_damaged_entry_is_rebuilt(kept_dir, damage):
    m, x = _Scaled(jnp.asarray(2.0), "square", 2), jnp.arange(3.0)
    _kept(m, x)
    (entry,) = kept_dir.glob("*.pkl")
    entry.write_bytes(damage)
    kp._in_memory.clear()  # a new process
    _check(_kept(m, x), m, x)
    assert kp.counts == {"loaded": 0, "stored": 2, "not_stored": 0}
    kp._in_memory.clear()
    _kept(m, x)
    assert kp.counts["loaded"] == 1


def test_least_recently_used_entries_are_deleted(kept_dir, monkeypatch):
    monkeypatch.setattr(kp, "MAX_ENTRIES", 2)
    m = _Scaled(jnp.asarray(2.0), "square", 2)
    for n in (1, 2, 3):
        _kept(m, jnp.arange(float(n)))
    assert len(list(kept_dir.glob("*.pkl"))) == 2


def test_off_under_a_trace_and_when_not_enabled(kept_dir):
    m, x = _Scaled(jnp.asarray(2.0), "square", 2), jnp.arange(3.0)
    out = jax.jit(lambda x: _kept(m, x).value)(x)
    np.testing.assert_array_equal(out, 2.0 * np.arange(3.0) ** 2)
    kp.enable(None)
    _check(_kept(m, x), m, x)
    assert kp.counts == {"loaded": 0, "stored": 0, "not_stored": 0}
    assert not kept_dir.exists()


def _with_callback(x):
    jax.debug.callback(lambda v: None, x)
    return 2 * x


_kept_with_callback = kp.kept_program(_with_callback)


def test_unwritable_directory_or_callbacks_compile_as_usual(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    kp.enable(blocker / "programs")  # under a file: cannot be created
    try:
        m, x = _Scaled(jnp.asarray(2.0), "square", 2), jnp.arange(3.0)
        _check(_kept(m, x), m, x)

        kp.enable(tmp_path / "programs")
        np.testing.assert_array_equal(_kept_with_callback(x), 2 * np.arange(3.0))
    finally:
        kp.enable(None)
    assert kp.counts == {"loaded": 0, "stored": 0, "not_stored": 2}
    assert not list((tmp_path / "programs").glob("*.pkl"))


_RUN = """
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import diffrax
import numpy as np
from jaxflight import _kept_programs as kp
from jaxflight._case import load_case, parse_case, read_case_text

name, duration, directory = sys.argv[1], sys.argv[2], sys.argv[3]
text = read_case_text(name)
case = load_case(name) if duration == "-" else parse_case(
    text.replace("duration = ", f"duration = {duration} # ", 1), source=name
)
kp.enable(directory)
kept = case.simulate(adjoint=diffrax.ForwardMode())
kp.enable(None)
plain = case.simulate(adjoint=diffrax.ForwardMode())
same = all(
    np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    for a, b in zip(jax.tree.leaves(kept), jax.tree.leaves(plain), strict=True)
)
same = same and jax.tree.structure(kept) == jax.tree.structure(plain)
print(json.dumps({"same": bool(same), **kp.counts}))
"""


def _twice(name, duration, directory):
    env = {**os.environ, "PYTHONPATH": str(REPO), "EQX_ON_ERROR": "nan"}
    runs = []
    for _ in range(2):  # two processes: the second loads what the first stored
        out = subprocess.run(
            [sys.executable, "-c", _RUN, name, duration, str(directory)],
            capture_output=True,
            text=True,
            env=env,
            check=True,
        )
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return runs


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,duration",
    [
        ("table1", "-"),
        ("point_mass_105mm", "-"),
        ("mccoy_308_6dof", "0.3"),
        ("reentry_fig1", "3.0"),
    ],
)
def test_a_new_process_loads_the_program_with_the_same_bits(tmp_path, name, duration):
    # The trajectory solutions hold a dense-output interpolation (the model's vector field,
    # a bound method of the model, in the output's static part); the point-mass and 6-DOF
    # programs call LAPACK (the ground-impact event's root find).
    first, second = _twice(name, duration, tmp_path / "programs")
    n = first["stored"]  # the solve and the case set-up (`eager_jit`)
    assert n >= 2 and first == {"same": True, "loaded": 0, "stored": n, "not_stored": 0}
    assert second == {"same": True, "loaded": n, "stored": 0, "not_stored": 0}


_CLI = """
import importlib, json, sys
from jaxflight._cli import main
rc = main(sys.argv[1:])
print(json.dumps(importlib.import_module("jaxflight._kept_programs").counts), file=sys.stderr)
sys.exit(rc)
"""


@pytest.mark.slow  # 15 s: three command runs, two cold compilations
def test_the_cli_keeps_programs_beside_its_compilation_cache(tmp_path):
    # point_mass_105mm: a program with LAPACK calls, whose handlers a loaded program must
    # find initialised (a segfault otherwise).
    env = {**os.environ, "PYTHONPATH": str(REPO), "XDG_CACHE_HOME": str(tmp_path)}
    env.pop("JAXFLIGHT_CACHE_DIR", None)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    kept = tmp_path / "jaxflight" / "jax" / "programs"
    cmd = [sys.executable, "-c", _CLI, "simulate", "point_mass_105mm", "--json"]
    runs, counts = [], []
    for i in range(3):
        if i == 1:
            # The program is now in JAX's own cache; an executable loaded from there
            # serialises without its machine code, so it must be compiled afresh to be kept.
            for entry in kept.glob("*.pkl"):
                entry.unlink()
        out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
        runs.append({k: v for k, v in json.loads(out.stdout).items() if k != "wall_time_s"})
        counts.append(json.loads(out.stderr.strip().splitlines()[-1]))
    n = counts[0]["stored"]
    assert n >= 2, counts  # the solve and the case set-up (`eager_jit`)
    stored = {"loaded": 0, "stored": n, "not_stored": 0}
    assert counts == [stored, stored, {"loaded": n, "stored": 0, "not_stored": 0}]
    assert len(list(kept.glob("*.pkl"))) == n
    assert runs[0] == runs[1] == runs[2]  # every printed digit
