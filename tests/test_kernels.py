"""The compiled kernels against their numpy references: the Van Loan series of ekf and a plain Joseph update."""

import math

import numpy as np
import pytest

from navfilter.core.filter import ekf, kernels


def sparse_jacobian(rng, n=22, nonzeros=50):
    a = np.zeros((n, n))
    rows, cols = rng.integers(0, n, nonzeros), rng.integers(0, n, nonzeros)
    a[rows, cols] = rng.normal(0.0, 0.3, nonzeros)
    return a


def random_covariance(rng, n=22):
    scale = np.exp(rng.uniform(-8, 3, n))  # variances over eleven decades, as the filter's
    c = rng.normal(size=(n, n))
    return np.outer(scale, scale) * (c @ c.T / n + np.eye(n))


def joseph_reference(x, p, y, hm, r, frozen):
    """The textbook update with numpy's products and inverse: K = P H^T S^-1, frozen rows of K zeroed."""
    s = hm @ p @ hm.T + r
    k = p @ hm.T @ np.linalg.inv(s)
    k[list(frozen), :] = 0.0
    i_kh = np.eye(len(x)) - k @ hm
    p_new = i_kh @ p @ i_kh.T + k @ r @ k.T
    return x + k @ y, 0.5 * (p_new + p_new.T), float(y @ np.linalg.solve(s, y))


@pytest.mark.parametrize("dt", [0.01, 0.2, 1.0])
def test_covariance_prediction_equals_the_numpy_van_loan_series(rng, dt):
    a, p, qc = sparse_jacobian(rng), random_covariance(rng), np.diag(np.exp(rng.uniform(-20, -2, 22)))
    f, q = ekf.van_loan_discretise(a, qc, dt)
    expected = ekf.predict_covariance(p, f, q)
    got = kernels.predict_covariance(p, a, qc, dt)
    assert np.array_equal(got, got.T)
    scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))  # each entry against its own magnitude
    assert np.max(np.abs(got - expected) / scale) < 1e-12


@pytest.mark.parametrize("m, frozen", [(1, ()), (2, ()), (3, ()), (1, (13, 14, 15)), (2, (10, 11, 12, 16))])
def test_joseph_update_equals_the_numpy_reference(rng, m, frozen):
    n = 22
    x, p = rng.normal(size=n), random_covariance(rng, n)
    hm = np.zeros((m, n))
    for row in range(m):
        hm[row, rng.choice(n, 4, replace=False)] = rng.normal(size=4)
    r = np.diag(rng.uniform(0.1, 1.0, m)) * np.mean(np.diag(hm @ p @ hm.T))
    y = rng.normal(size=m)
    mask = np.zeros(n, dtype=bool)
    mask[list(frozen)] = True
    x_new, p_new, nis, status = kernels.joseph_update(x, p, y, hm, r, mask, math.inf)
    x_ref, p_ref, nis_ref = joseph_reference(x, p, y, hm, r, frozen)
    assert status == kernels.ACCEPTED
    assert nis == pytest.approx(nis_ref, rel=1e-12)
    assert np.allclose(x_new, x_ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(x)))
    scale = np.sqrt(np.outer(np.diag(p), np.diag(p)))
    assert np.max(np.abs(p_new - p_ref) / scale) < 1e-12
    assert np.array_equal(p_new, p_new.T)
    assert np.all(x_new[list(frozen)] == x[list(frozen)])


def test_joseph_update_refuses_what_the_reference_cannot_use(rng):
    n = 22
    x, p = rng.normal(size=n), random_covariance(rng, n)
    hm = np.zeros((2, n))
    hm[0, 0] = hm[1, 1] = 1.0
    no_frozen = np.zeros(n, dtype=bool)
    # S not positive definite: R makes it indefinite
    r = -np.diag(np.diag(hm @ p @ hm.T)) * 2.0
    out = kernels.joseph_update(x, p, np.ones(2), hm, r, no_frozen, math.inf)
    assert out[3] == kernels.SINGULAR and out[0] is x and out[1] is p
    out = kernels.joseph_update(x, p, np.array([np.nan, 0.0]), hm, np.eye(2), no_frozen, math.inf)
    assert out[3] == kernels.NON_FINITE and out[0] is x
    s = hm @ p @ hm.T + np.eye(2)
    y = np.array([3.0, -1.0]) * np.sqrt(np.diag(s))
    nis = float(y @ np.linalg.solve(s, y))
    out = kernels.joseph_update(x, p, y, hm, np.eye(2), no_frozen, nis * 0.999)
    assert out[3] == kernels.GATED and out[2] == pytest.approx(nis, rel=1e-12) and out[1] is p
    assert kernels.joseph_update(x, p, y, hm, np.eye(2), no_frozen, nis * 1.001)[3] == kernels.ACCEPTED
