"""Test configuration: float64 everywhere (accuracy tests), shared fixtures."""

import jax

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import jaxflight as jf  # noqa: E402


@pytest.fixture(scope="session")
def table1_case():
    """The embedded Table 1 case."""
    return jf.table1()


@pytest.fixture(scope="session")
def table1_params(table1_case):
    """Nondimensional parameters of the Table 1 missile."""
    return table1_case.config.nondimensional()
