"""Banded marginals of a factor graph equal GTSAM's where GTSAM computes them."""

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B, V, X

from estimation.graph.marginals import translation_marginals


def _chain(K: int, rot_sigma: float, trans_sigma: float, seed: int = 0):
    """Poses joined by noisy relative poses (rotation tight, translation loose), velocities and biases
    with unary priors: the variable kinds and key layout of Smoother 4's graph."""
    rng = np.random.default_rng(seed)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, rot_sigma)))
    for k in range(K):
        rot = gtsam.Rot3.RzRyRx(*rng.normal(0, 0.3, 3))
        v.insert(X(k), gtsam.Pose3(rot, rng.normal(0, 50, 3)))
        v.insert(V(k), rng.normal(0, 1, 3))
        v.insert(B(k), gtsam.imuBias.ConstantBias())
        g.add(gtsam.PriorFactorVector(V(k), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
        bias_prior = gtsam.noiseModel.Isotropic.Sigma(6, 0.1)
        g.add(gtsam.PriorFactorConstantBias(B(k), gtsam.imuBias.ConstantBias(), bias_prior))
        if k:
            sig = np.r_[np.full(3, rot_sigma), rng.uniform(0.5, 2.0, 3) * trans_sigma]
            rel = gtsam.Pose3(gtsam.Rot3.RzRyRx(*rng.normal(0, 0.1, 3)), rng.normal(0, 10, 3))
            g.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), rel, gtsam.noiseModel.Diagonal.Sigmas(sig)))
        if k % 7 == 3:  # a position fix now and then (unary, as the GPS factors)
            g.add(gtsam.GPSFactor(X(k), rng.normal(0, 50, 3), gtsam.noiseModel.Isotropic.Sigma(3, 2.5)))
    return g, v


@pytest.mark.parametrize("rot_sigma, trans_sigma", [(1e-3, 1.0), (1e-7, 100.0)])
def test_translation_marginals_equal_gtsam(rot_sigma, trans_sigma):
    K = 40
    g, v = _chain(K, rot_sigma, trans_sigma)
    m = gtsam.Marginals(g, v)
    ref = np.array([m.marginalCovariance(X(k))[3:, 3:] for k in range(K)])
    P = translation_marginals(g, v, [X(k) for k in range(K)])
    np.testing.assert_allclose(P, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
