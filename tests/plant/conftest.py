"""Shared fixtures of the plant tests."""

import pytest

import flexarm as fa


@pytest.fixture(scope="session")
def r1():
    return fa.Apparatus.reference()
