import math

import numpy as np
import pytest

import qpsteer

BETA = math.radians(54.73)


@pytest.fixture
def pyr() -> qpsteer.CMGArray:
    return qpsteer.pyramid()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


def fd_jacobian(array: qpsteer.CMGArray, theta: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(array.n):
        e = np.zeros(array.n)
        e[i] = eps
        cols.append((array.momentum(theta + e) - array.momentum(theta - e)) / (2 * eps))
    return np.array(cols).T


def six_cmg_array() -> qpsteer.CMGArray:
    """A six-CMG roof-like array (gimbal axes on a cone), for n > 4 paths."""
    b = math.radians(60.0)
    gimbal, rotor = [], []
    for i in range(6):
        a = 2 * math.pi * i / 6
        g = np.array([math.sin(b) * math.cos(a), math.sin(b) * math.sin(a), math.cos(b)])
        r = np.array([-math.sin(a), math.cos(a), 0.0])
        gimbal.append(g)
        rotor.append(r)
    return qpsteer.CMGArray(gimbal, rotor, 1.0)
