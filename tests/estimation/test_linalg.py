"""Guards of estimation.linalg: the one implementation of the covariance algebra."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from estimation import linalg


@pytest.mark.parametrize("m", [1, 2, 3, 4, 8])
def test_quadratic_logdet_and_log_likelihood_equal_the_textbook_formulas(m):
    rng = np.random.default_rng(m)
    A = rng.normal(size=(m, m))
    S = A @ A.T + 0.1 * np.eye(m)
    S[0, -1] += 1e-13  # slightly asymmetric, as round-off leaves an innovation covariance: symmetrised
    nu = rng.normal(size=m)
    maha, logdet = linalg.quadratic_logdet(nu, S)
    Ss = linalg.symmetrize(S)
    assert maha == pytest.approx(nu @ np.linalg.solve(Ss, nu), rel=1e-12)
    assert logdet == pytest.approx(np.linalg.slogdet(Ss)[1], rel=1e-12, abs=1e-12)
    assert linalg.gaussian_log_likelihood(nu, S) == pytest.approx(multivariate_normal(cov=Ss).logpdf(nu), rel=1e-12)


def test_an_indefinite_covariance_has_no_quadratic_form_and_a_finite_clipped_likelihood():
    S = np.diag([1.0, -1e-3])
    assert linalg.quadratic_logdet(np.ones(2), S) is None
    ll = linalg.gaussian_log_likelihood(np.ones(2), S)  # eigenvalue clipped to 1e-12: very unlikely, finite
    assert np.isfinite(ll) and ll < -1e11
    w, V = linalg.clipped_eigh(S)
    assert w.min() == pytest.approx(1e-12, rel=1e-6, abs=0) and np.all(np.isfinite(linalg.robust_sqrt(S)))
