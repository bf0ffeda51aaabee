"""Shared test set-up: strict floating point (a stray overflow or invalid operation fails loudly)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def strict_numerics():
    with np.errstate(all="raise"):
        yield
