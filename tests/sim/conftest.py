"""Shared fixtures of the closed-loop tests."""

import pytest

import flexarm as fa
from flexarm.controllers import make_controller


@pytest.fixture(scope="session")
def r1():
    return fa.Apparatus.reference()


@pytest.fixture
def nominal(r1):
    """A fresh nominal LQG (its design is cached across tests)."""
    return make_controller("nominal", r1)
