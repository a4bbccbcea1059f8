"""Test configuration: float64 everywhere (accuracy tests), shared fixtures."""

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

import jax

jax.config.update("jax_enable_x64", True)

import pytest

import jaxflight as jf

@pytest.fixture(scope="session")
def table1_case():
    """The embedded Table 1 case."""
    return jf.table1()

@pytest.fixture(scope="session")
def table1_params(table1_case):
    """Nondimensional parameters of the Table 1 missile."""
    return table1_case.config.nondimensional()
