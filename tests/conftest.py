"""Test configuration: float64 on (the library never does it), shared objects built once."""

import jax

jax.config.update("jax_enable_x64", True)

import pytest

import jaxsiren as js


@pytest.fixture(scope="session")
def cosmo():
    return js.FlatLambdaCDM(H0=67.8, Om=0.308)


@pytest.fixture(scope="session")
def net_et():
    return js.network("ET")


@pytest.fixture(scope="session")
def net_etce():
    return js.network("ET+CE")
