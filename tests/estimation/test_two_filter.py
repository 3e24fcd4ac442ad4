"""Guards of the quaternion handling of the two-filter combination (eq. 17-18)."""

import numpy as np
from scipy.spatial.transform import Rotation

from estimation import model
from estimation.attitude import error_covariance as attitude_error_covariance
from estimation.attitude import tangent as quaternion_tangent
from estimation.attitude import tangent_inverse as quaternion_tangent_inverse
from estimation.two_filter import two_filter_combine

Q = model.QUAT


def _random_estimate(rng, K, q_mean=None, att_sigma=0.02):
    """K random 16-state estimates with a consistent rank-15 covariance (3-dof attitude)."""
    x = np.zeros((K, 16))
    x[:, model.VEL] = rng.normal([80, 0, 3], 2, size=(K, 3))
    q = Rotation.random(K, random_state=rng).as_quat(scalar_first=True) if q_mean is None else q_mean
    x[:, Q] = q
    x[:, model.POS] = rng.normal(0, 50, size=(K, 3))
    x[:, 10:] = rng.normal(0, 0.01, size=(K, 6))
    A = rng.normal(0, 1, size=(K, 15, 15)) * 0.3
    Pe = A @ np.swapaxes(A, 1, 2) + np.eye(15) * 0.05
    Pe[:, 3:6, :] *= att_sigma
    Pe[:, :, 3:6] *= att_sigma
    U = np.zeros((K, 16, 15))
    U[:, np.r_[0:3, 7:16], np.r_[0:3, 6:15]] = 1.0
    U[:, 3:7, 3:6] = quaternion_tangent_inverse(x[:, Q])
    return x, U @ Pe @ np.swapaxes(U, 1, 2), Pe


def test_tangent_maps_are_inverse_and_annihilate_the_norm_direction():
    rng = np.random.default_rng(0)
    q = Rotation.random(20, random_state=rng).as_quat(scalar_first=True)
    G, Xi = quaternion_tangent(q), quaternion_tangent_inverse(q)
    np.testing.assert_allclose(G @ Xi, np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", G, q), 0.0, atol=1e-12)


def test_sign_of_backward_quaternion_does_not_change_the_smoothed_estimate():
    rng = np.random.default_rng(1)
    x_f, P_f, _ = _random_estimate(rng, 10)
    x_b, P_b, _ = _random_estimate(rng, 10, q_mean=x_f[:, Q])
    x_b[:, Q] = (Rotation.from_quat(x_f[:, Q], scalar_first=True) * Rotation.from_rotvec(
        rng.normal(0, 0.05, (10, 3)))).as_quat(scalar_first=True)
    x1, P1 = two_filter_combine(x_f, P_f, x_b, P_b, quat=Q)
    flip = np.ones(16)
    flip[Q] = -1.0
    x2, P2 = two_filter_combine(x_f, P_f, x_b * flip, P_b * np.outer(flip, flip), quat=Q)
    np.testing.assert_allclose(x1, x2, atol=1e-12)
    np.testing.assert_allclose(P1, P2, atol=1e-12)
    # and the smoothed quaternion is unit norm with no variance along itself
    np.testing.assert_allclose(np.linalg.norm(x1[:, Q], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", P1[:, Q, Q], x1[:, Q]), 0.0, atol=1e-12)


def test_attitudes_fuse_as_inverse_variance_weighted_rotation_angle():
    # about one axis rotations commute: the fused angle is the scalar inverse-variance
    # mean of 0 (forward) and theta (backward), its variance the harmonic combination
    theta, sf2, sb2 = 0.3, 0.01**2, 0.02**2
    x_f = np.zeros(16)
    x_f[Q] = [1, 0, 0, 0]
    x_b = x_f.copy()
    x_b[Q] = Rotation.from_rotvec([0, 0, theta]).as_quat(scalar_first=True)
    P_f, P_b = np.eye(16), 2 * np.eye(16)
    for x, P, s2 in ((x_f, P_f, sf2), (x_b, P_b, sb2)):
        Xi = quaternion_tangent_inverse(x[Q])
        P[Q, Q] = s2 * Xi @ Xi.T
    x_s, P_s = two_filter_combine(x_f, P_f, x_b, P_b, quat=Q)
    w = sb2 / (sf2 + sb2)
    angle = Rotation.from_quat(x_s[Q], scalar_first=True).as_rotvec()
    np.testing.assert_allclose(angle, [0, 0, theta * (1 - w)], atol=1e-12)
    Pe = attitude_error_covariance(x_s, P_s, Q)
    assert np.isclose(Pe[5, 5], sf2 * sb2 / (sf2 + sb2), rtol=1e-10)
    np.testing.assert_allclose(P_s[0:3, 0:3], np.eye(3) * 2 / 3, atol=1e-12)


def test_equal_attitudes_fuse_exactly_as_the_error_state_vector_combination():
    # with q_f = q_b the quaternion path reduces to eq. (17)-(18) on the 15-dim error
    # state; this guards the index plumbing including attitude-position cross terms
    rng = np.random.default_rng(2)
    x_f, P_f, Pe_f = _random_estimate(rng, 6)
    x_b, P_b, Pe_b = _random_estimate(rng, 6, q_mean=x_f[:, Q])
    x_s, P_s = two_filter_combine(x_f, P_f, x_b, P_b, quat=Q)
    e_f, e_b = (np.concatenate([x[:, :3], np.zeros((6, 3)), x[:, 7:]], axis=1) for x in (x_f, x_b))
    Pe_s = np.linalg.inv(np.linalg.inv(Pe_f) + np.linalg.inv(Pe_b))  # eq. (17) literally
    e_s = np.einsum("kij,kj->ki", Pe_s, np.einsum("kij,kj->ki", np.linalg.inv(Pe_b), e_b)
                    + np.einsum("kij,kj->ki", np.linalg.inv(Pe_f), e_f))  # eq. (18)
    np.testing.assert_allclose(np.delete(x_s, [3, 4, 5, 6], axis=1), np.delete(e_s, [3, 4, 5], axis=1), atol=1e-9)
    q_expected = (Rotation.from_quat(x_f[:, Q], scalar_first=True)
                  * Rotation.from_rotvec(e_s[:, 3:6])).as_quat(scalar_first=True)
    assert np.allclose(np.abs(np.sum(q_expected * x_s[:, Q], axis=1)), 1.0, atol=1e-12)
    # the attitude block is re-centred at q_s with J_r(delta); position blocks are untouched
    np.testing.assert_allclose(P_s[:, 7:10, 7:10], Pe_s[:, 6:9, 6:9], atol=1e-9)


def test_vector_space_combination_never_exceeds_either_input_covariance():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(50, 5, 5)), rng.normal(size=(50, 5, 5))
    P_f, P_b = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(5), 1e6 * (B @ B.transpose(0, 2, 1)) + np.eye(5)
    _, P_s = two_filter_combine(rng.normal(size=(50, 5)), P_f, rng.normal(size=(50, 5)), P_b)
    for P in (P_f, P_b):
        assert np.linalg.eigvalsh(P - P_s).min() > -1e-9 * np.abs(P).max()


def test_gated_fusion_equals_eq_17_18_when_consistent_and_keeps_the_forward_block_that_fails():
    from estimation.smoother import FUSION_BLOCKS
    rng = np.random.default_rng(5)
    x_f, P_f, _ = _random_estimate(rng, 6)
    x_b, P_b, _ = _random_estimate(rng, 6, q_mean=x_f[:, Q])
    x_b[:, np.r_[0:3, 7:16]] = x_f[:, np.r_[0:3, 7:16]] + 0.1  # well inside both covariances
    ref = two_filter_combine(x_f, P_f, x_b, P_b, quat=Q)
    got = two_filter_combine(x_f, P_f, x_b, P_b, quat=Q, gate=(5.0, FUSION_BLOCKS))
    assert got[2].all()
    np.testing.assert_allclose(got[0], ref[0], atol=1e-10)
    np.testing.assert_allclose(got[1], ref[1], atol=1e-10)
    # a backward position 1 km off (a backward filter locked onto a jammed GPS): that block is not fused,
    # the others are fused as the marginal measurement H x_b, R = H P_b H^T
    x_b[:, model.POS] += 1000.0
    x_s, P_s, keep = two_filter_combine(x_f, P_f, x_b, P_b, quat=Q, gate=(5.0, FUSION_BLOCKS))
    assert not keep[:, 2].any() and keep[:, [0, 1, 3, 4]].all()
    other = np.r_[0:3, 10:16]  # velocity and biases in the 16-state
    e_f, Pe_f = np.zeros((6, 15)), attitude_error_covariance(x_f, P_f, Q)
    e_f[:, np.r_[0:3, 6:15]] = x_f[:, np.r_[0:3, 7:16]]
    e_b, Pe_b = e_f.copy(), attitude_error_covariance(x_b, P_b, Q)
    e_b[:, np.r_[0:3, 6:15]] = x_b[:, np.r_[0:3, 7:16]]
    H = np.r_[0:6, 9:15]  # velocity, attitude (equal here), biases of the error state
    S = Pe_f[:, H][:, :, H] + Pe_b[:, H][:, :, H]
    K = np.einsum("kij,kjl->kil", Pe_f[:, :, H], np.linalg.inv(S))
    e_s = e_f + np.einsum("kij,kj->ki", K, (e_b - e_f)[:, H])
    np.testing.assert_allclose(x_s[:, other], e_s[:, np.r_[0:3, 9:15]], atol=1e-8)
    np.testing.assert_allclose(x_s[:, model.POS], e_s[:, 6:9], atol=1e-8)  # moved only through the correlations
    assert np.all(np.abs(x_s[:, model.POS] - x_f[:, model.POS]) < 5.0)
