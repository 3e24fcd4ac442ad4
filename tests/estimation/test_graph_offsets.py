"""The GPS offset chain of Smoother 4 (estimation.graph.factors.add_offset_chain) is the exact
first-order Gauss-Markov discretisation: stationary variance sigma^2 at every keyframe, correlation
exp(-|t_i - t_j| / tau) between any two, on uneven keyframe intervals."""

import gtsam
import numpy as np
from gtsam.symbol_shorthand import O

from estimation.graph import factors


def test_the_offset_chain_is_a_stationary_gauss_markov_process():
    sigma, tau = 250.0, 200.0
    t = np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(0.05, 30.0, 20)])  # uneven, up to 30 s
    g = gtsam.NonlinearFactorGraph()
    factors.add_offset_chain(g, t, sigma, tau)
    v = gtsam.Values()
    for k in range(len(t)):
        v.insert(O(k), np.zeros(2))
    m = gtsam.Marginals(g, v)
    for k in (0, 7, len(t) - 1):
        np.testing.assert_allclose(m.marginalCovariance(O(k)), sigma**2 * np.eye(2), rtol=1e-9)
    keys = gtsam.KeyVector([O(3), O(11)])
    joint = m.jointMarginalCovariance(keys).at(O(3), O(11))
    np.testing.assert_allclose(joint, sigma**2 * np.exp(-(t[11] - t[3]) / tau) * np.eye(2), rtol=1e-9)


def test_an_offset_fix_measures_position_plus_offset():
    """z = p + b: the factor's error and its Jacobians (pose: right perturbation, translation R)."""
    pose = gtsam.Pose3(gtsam.Rot3.RzRyRx(0.2, -0.1, 1.3), np.array([10.0, -4.0, -30.0]))
    b, z = np.array([3.0, -7.0]), np.array([12.0, -10.0])
    g = gtsam.NonlinearFactorGraph()
    factors.add_offset_fix_factors(g, np.array([0]), z[None], np.eye(2)[None] * 4.0)
    v = gtsam.Values()
    v.insert(gtsam.symbol_shorthand.X(0), pose)
    v.insert(O(0), b)
    f = g.at(0)
    np.testing.assert_allclose(f.unwhitenedError(v), pose.translation()[:2] + b - z)
    lin = f.linearize(v)
    A = lin.jacobian()[0]  # whitened [pose (6) | offset (2)]
    np.testing.assert_allclose(A[:, :3], 0.0, atol=1e-12)
    np.testing.assert_allclose(A[:, 3:6], pose.rotation().matrix()[:2] / 2.0, atol=1e-12)
    np.testing.assert_allclose(A[:, 6:], np.eye(2) / 2.0, atol=1e-12)
