"""The phasor engine forms are declared by the models (contract hook `engine_form`).

Checks: each yaw–roll model names its form and the form's flags follow its equations; the
declared state size equals the engine state `init` builds; a model without a form is
refused with a clear error; the engine modules never switch on model classes.
"""

import ast
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

import jaxflight as jf
from jaxflight._ensemble import engine
from jaxflight._ensemble.engine_forms import InducedRollForm, YawRollForm, form_of

PACKAGE = Path(jf.__file__).parent


@pytest.fixture(scope="module")
def params(table1_case):
    return table1_case.config.nondimensional()


def _spin(t):
    return 50.0 + 10.0 * t


@pytest.mark.parametrize(
    "model, form_type, free_roll, nonlinear",
    [
        (jf.CoupledYawRoll(), YawRollForm, True, True),
        (jf.PrescribedRoll(), YawRollForm, False, True),
        (jf.PrescribedRoll(spin=_spin), YawRollForm, False, True),
        (jf.LinearTricyclic(), YawRollForm, False, False),
        (jf.InducedRoll(), InducedRollForm, True, None),
    ],
)
def test_models_declare_their_forms(model, form_type, free_roll, nonlinear, params):
    form = model.engine_form(params)
    assert type(form) is form_type
    assert form.model is model
    assert form.free_roll is free_roll
    if nonlinear is not None:
        assert form.nonlinear is nonlinear
        assert form.spin is getattr(model, "spin", None)
    # The declared state size is the engine state (and constants) `init` builds.
    n = 3
    xi0 = jnp.full(n, 0.05 + 0.01j)
    dxi0 = jnp.full(n, 0.001j)
    y, const = form.init(params, xi0, dxi0, jnp.zeros(n), jnp.full(n, 0.01))
    reals = sum(
        (2 if jnp.iscomplexobj(leaf) else 1) * leaf.size // n
        for leaf in jax.tree.leaves((y, const))
    )
    assert reals == form.state_reals


def test_phasor_dropped_only_when_orientation_cannot_act(params):
    # The Table 1 missile has Maple–Synge terms: the coupled form integrates the phasor; with
    # them and the trim zeroed it does not; unknown (None) or traced params keep it.
    assert jf.CoupledYawRoll().engine_form(params).phasor
    names = ("CNgd2", "Cmgd2", "Clgd4", "trim_re", "trim_im")
    flat = eqx.tree_at(
        lambda p: [getattr(p, k) for k in names], params, [jnp.asarray(0.0)] * len(names)
    )
    assert not jf.CoupledYawRoll().engine_form(flat).phasor
    assert jf.CoupledYawRoll().engine_form(None).phasor
    # The linear model ignores the Maple–Synge terms: only the trim matters.
    assert not jf.LinearTricyclic().engine_form(flat).phasor
    assert jax.jit(lambda p: jnp.asarray(jf.CoupledYawRoll().engine_form(p).phasor))(flat)


def test_bytes_per_sample_uses_the_form_state():
    settings = engine.EnsembleSettings(duration=1.0, method="dop853-phasor")
    # (stages + 3) states + carry (2 states) + 16 outputs + an int32, float64.
    expect = {jf.CoupledYawRoll(): 8, jf.InducedRoll(): 14}
    for model, reals in expect.items():
        assert engine.bytes_per_sample(model, settings) == (12 + 3 + 2) * reals * 8 + 16 * 8 + 4


def test_a_model_without_a_form_is_refused():
    assert jf.PointMass().engine_form() is None
    assert jf.MurphyCubic().engine_form() is None
    with pytest.raises(TypeError, match="run_model_chunk"):
        form_of(jf.PointMass())


def test_engine_modules_do_not_switch_on_model_classes():
    models = {cls.__name__ for cls in jf.MODELS.values()}
    for name in ("engine.py", "engine_forms.py", "contract_engine.py", "driver.py", "job.py"):
        tree = ast.parse((PACKAGE / "_ensemble" / name).read_text())
        named = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        named |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        assert not named & models, (name, named & models)
        text = (PACKAGE / "_ensemble" / name).read_text()
        assert "__name__ ==" not in text.replace('if __name__ == "__main__":', "")


@pytest.mark.parametrize(
    "model, frozen",
    [
        (jf.CoupledYawRoll(), ()),
        (jf.PrescribedRoll(), (4,)),
        (jf.PrescribedRoll(spin=_spin), ()),
        (jf.LinearTricyclic(), (2, 4)),
        (jf.InducedRoll(), ()),
    ],
)
def test_frozen_leaves_are_those_with_zero_derivative(model, frozen, params):
    # The Table 1 missile without trim: the linear model drops the phasor (z held at 1),
    # a constant imposed spin holds p̄. Checked against the form's own right-hand side at a
    # generic state: the frozen leaves' derivatives are exactly zero, no other leaf's is.
    p = eqx.tree_at(lambda q: (q.trim_re, q.trim_im), params, (jnp.asarray(0.0),) * 2)
    form = model.engine_form(p)
    assert form.frozen_leaves() == frozen
    n = 4
    xi0 = jnp.linspace(0.02, 0.2, n) * (1 + 0.3j)
    y, const = form.init(p, xi0, 0.01j * xi0, jnp.linspace(0.1, 2.0, n), jnp.full(n, 0.02))
    k = form.rhs(jnp.full(n, 3.0), y, (p, const))
    for i, leaf in enumerate(k):
        assert bool(jnp.all(leaf == 0)) is (i in frozen), (i, leaf)


@pytest.mark.slow
def test_held_leaves_give_the_integrated_results(params, monkeypatch):
    """Holding the frozen leaves (`HeldForm`) instead of integrating them changes no
    output bit: linear model (phasor and p̄ held), per-sample C*_mα, error ratios, the
    stop/diverged classification and a non-finite sample included."""
    p = eqx.tree_at(lambda q: (q.trim_re, q.trim_im), params, (jnp.asarray(0.0),) * 2)
    n = 32
    p = eqx.tree_at(lambda q: q.Cma, p, p.Cma * jnp.linspace(0.8, 1.2, n))
    xi0 = jnp.linspace(0.02, 0.6, n) * (1 + 0.5j)
    # The last sample's p̄₀ is NaN: held for the step as 0, reported as given.
    pbar0 = jnp.full(n, 0.05).at[-1].set(jnp.nan)
    init = (xi0, 0.002j * xi0, jnp.linspace(0.0, 3.0, n), pbar0)
    settings = engine.EnsembleSettings(duration=2.0, aoa_limit=0.5, tile=16)
    model = jf.LinearTricyclic()
    held = engine.run_chunk(model, p, *init, settings, threads=1)
    assert model.engine_form(p).frozen_leaves() == (2, 4)
    monkeypatch.setattr(YawRollForm, "frozen_leaves", lambda self: ())
    integrated = engine.run_chunk(model, p, *init, settings, threads=1)
    assert int(held.result[-1]) == int(jf.RESULTS.code("nonfinite"))
    assert jnp.isnan(held.final_roll_rate[-1])
    for name in (
        "max_total_aoa",
        "final_state",
        "final_roll_rate",
        "result",
        "error_ratio",
        "stop_time",
    ):
        a, b = (jnp.asarray(getattr(o, name)) for o in (held, integrated))
        assert bool(jnp.all((a == b) | (jnp.isnan(a) & jnp.isnan(b)))), name
