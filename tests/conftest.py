"""Shared test set-up: strict floating point (a stray overflow, division by zero or invalid operation fails loudly; underflow to zero is benign)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def strict_numerics():
    with np.errstate(divide="raise", over="raise", invalid="raise", under="ignore"):
        yield
