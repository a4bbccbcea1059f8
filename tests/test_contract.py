"""The model contract: every registered model declares it, `simulate` uses only it, and the
package has no import cycles."""

import ast
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

PACKAGE = Path(jf.__file__).parent
POINT_MASS_CASE = PACKAGE / "cases" / "point_mass_105mm.toml"


def _case_for(model):
    if model.name == "murphy_cubic":
        return jf.load_case(PACKAGE / "cases" / "circular_cubic.toml")
    if model.name in ("six_dof", "modified_point_mass"):
        return jf.load_case(PACKAGE / "cases" / "m1_105mm.toml")
    if model.name == "reentry":
        return jf.load_case(PACKAGE / "cases" / "reentry_fig1.toml")
    if model.independent_variable == "time":
        return jf.load_case(POINT_MASS_CASE)
    return jf.table1()


@pytest.mark.parametrize("name", sorted(jf.MODELS))
def test_registered_models_declare_the_contract(name):
    cls = jf.MODELS[name]
    model = cls()
    assert isinstance(model, jf.AbstractModel)
    assert model.name == name
    assert len(model.state_names) == len(model.state_units) > 0
    assert model.independent_variable in ("time", "arclength")
    assert model.summary_units and all(isinstance(u, str) for u in model.summary_units.values())
    case = _case_for(model)
    assert isinstance(case.initial, model.initial_state_type)
    params = model.parameters(case.config)
    model.check_parameters(params)
    y0 = model.init(params, case.initial)
    assert y0.shape == (len(model.state_names),)
    dy = model.vector_field(jnp.asarray(0.0), y0, params)
    assert dy.shape == y0.shape and bool(jnp.all(jnp.isfinite(dy)))
    assert float(model.to_independent(params, jnp.asarray(0.0))) == 0.0
    assert float(model.independent_rate(params)) > 0.0
    # Outcomes are RESULTS items (the enumeration), not bare integers.
    t0 = jnp.asarray(0.0)
    for outcome in (model.final_result(params, t0, y0), model.stop_result(params, t0, y0)):
        assert isinstance(outcome, jf.RESULTS), type(outcome)
    nan_state = jnp.full_like(y0, jnp.nan)
    assert jf.RESULTS.name(model.stop_result(params, t0, nan_state)) == "nonfinite"


def test_simulate_rejects_the_wrong_initial_state_type():
    case = jf.load_case(POINT_MASS_CASE)
    with pytest.raises(TypeError, match="LaunchState"):
        jf.simulate(jf.PointMass(), case.config, jf.ModalInitialState(k1=0.1), duration=10.0)
    with pytest.raises(TypeError, match="PointMassConfiguration"):
        jf.simulate(jf.PointMass(), jf.table1().config, case.initial, duration=10.0)


def test_stop_state_does_not_depend_on_the_save_grid(table1_case):
    # Save grids of the same length share one compilation: `end` saves the final time,
    # `coarse` stops saving a second before it; the stop fields still describe the end.
    c = table1_case
    model = jf.CoupledYawRoll()
    end = jf.simulate(model, c.config, c.initial, duration=3.0, ts=jnp.array([0.0, 3.0]))
    coarse = jf.simulate(model, c.config, c.initial, duration=3.0, ts=jnp.array([0.0, 2.0]))
    assert float(coarse.time[-1]) == pytest.approx(2.0)
    assert abs(float(coarse.roll_rate[-1]) - float(end.roll_rate[-1])) > 1e-3
    for sol in (end, coarse):
        np.testing.assert_allclose(float(sol.stop_roll_rate), float(end.roll_rate[-1]), rtol=1e-6)
        np.testing.assert_allclose(complex(sol.stop_xi), complex(end.xi[-1]), rtol=1e-6)
        np.testing.assert_allclose(
            np.asarray(sol.stop_state), np.asarray(end.state[-1]), rtol=1e-6, atol=1e-12
        )
    # Diverging between save points: the stop state is at the aoa_limit crossing.
    init = jf.ModalInitialState(k1=0.35, k2=0.0, roll_rate=0.0)
    div = jf.simulate(model, c.config, init, duration=3.0, ts=jnp.array([0.0, 2.0]), aoa_limit=1.0)
    assert int(div.result) == jf.RESULTS.code("diverged")
    assert (
        bool(jf.RESULTS.item(div.result) == jf.RESULTS.diverged) and div.result_name == "diverged"
    )
    assert div.result.dtype == jnp.int32 and not bool(div.succeeded)
    assert abs(complex(div.stop_xi)) > 1.0 > float(np.max(np.abs(np.asarray(div.xi)[:1])))
    summaries = model.summaries(div)
    assert set(summaries) == set(jf.CoupledYawRoll.summary_units)
    assert float(summaries["max_total_aoa"]) == pytest.approx(abs(complex(div.stop_xi)))
    assert float(summaries["stop_time"]) == pytest.approx(float(div.stop_time))


# --- import graph -----------------------------------------------------------------------


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _runtime_only(tree):
    """`tree` without its `if TYPE_CHECKING:` blocks (imports for type checkers only)."""

    class Strip(ast.NodeTransformer):
        def visit_If(self, node):
            test = node.test
            name = test.attr if isinstance(test, ast.Attribute) else getattr(test, "id", "")
            return node.orelse or None if name == "TYPE_CHECKING" else self.generic_visit(node)

    return Strip().visit(tree)


def _import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        deps = set()
        for node in ast.walk(_runtime_only(ast.parse(path.read_text()))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    deps.add(sub if sub in modules else target)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_import_graph_walker_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]


def test_no_import_cycles():
    graph = _import_graph()
    assert "jaxflight._models.point_mass" in graph
    assert "jaxflight._models.base" in graph["jaxflight._models.point_mass"]
    assert not _cycles(graph), f"import cycles: {[sorted(c) for c in _cycles(graph)]}"
    # The executors and the run loop import the job; the job imports neither.
    assert "jaxflight._ensemble.job" in graph["jaxflight._ensemble.executors"]
    assert (
        not {"jaxflight._ensemble.driver", "jaxflight._ensemble.executors"}
        & graph["jaxflight._ensemble.job"]
    )


def test_simulate_does_not_switch_on_model_types():
    # `simulate` calls only the contract: no model class is named in its module.
    tree = ast.parse((PACKAGE / "_simulate.py").read_text())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    concrete = {cls.__name__ for cls in jf.MODELS.values()}
    assert not names & (concrete | {"FlightSolution", "NondimensionalParameters"})
