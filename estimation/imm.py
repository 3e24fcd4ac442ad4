"""Interacting Multiple Model estimator with a bank of UKFs (Bar-Shalom et al. 2004, pp. 453-460).

Paper setting: two models that differ only in R: model 1 trusts the GPS, model 2 has
the GPS variances x100; Pi = [[0.96, 0.04], [0.04, 0.96]], gamma_0 = [0.5, 0.5].

Choices stated (and why):

* **Cycle = one GPS epoch.**  The paper runs the adaptive machinery "whenever a new
  GPS measurement is available"; Pi is therefore a per-GPS-epoch transition matrix.
  Between GPS epochs both model-matched filters propagate and assimilate the other
  sensors identically (their R are equal there).
* **Mixing right after the probability update** at a GPS epoch, i.e. at the start
  of the next cycle (Bar-Shalom's step 1 applied to the k-1|k-1 estimates).  The
  combined output between epochs is the combination of the mixed estimates with the
  predicted probabilities c_j = sum_i Pi_ij mu_i, which equals the combination of
  the unmixed ones with mu (law of total covariance).
* **Likelihood from the GPS block only.**  At a GPS epoch the model-matched filters
  assimilate the whole measurement vector of that instant, but rho_j is the Gaussian
  density of the GPS part of the innovation under the GPS block of P_yy^j: the other
  sensors have the same model in both filters and would only add noise to the model
  comparison.
* **Quaternions** are sign-aligned to the most probable model's quaternion before any
  weighted average, the mean quaternion is renormalised, and the spread terms use the
  aligned quaternions.
* The model probabilities are computed from log-likelihoods shifted by their maximum
  (no underflow when a jammed GPS is hundreds of sigma off).
"""

from __future__ import annotations

import numpy as np

from estimation import attitude, model
from estimation.linalg import symmetrize

PAPER_TRANSITION = np.array([[0.96, 0.04], [0.04, 0.96]])
PAPER_PRIOR = np.array([0.5, 0.5])
PAPER_GPS_SCALE = 100.0  # model 2: GPS variances x100


def imm_combine(xs: np.ndarray, Ps: np.ndarray, weights: np.ndarray):
    """Moment-matched combination sum_j w_j N(x_j, P_j) -> (x, P), quaternion-aware."""
    weights = np.asarray(weights, dtype=float)
    ref = xs[int(np.argmax(weights)), model.QUAT]
    flip = xs[:, model.QUAT] @ ref < 0.0
    xs = attitude.align_rows(xs, ref, model.QUAT)
    if flip.any():  # q -> -q flips the quaternion's covariance with every other state: P_j -> S P_j S
        s = np.ones(xs.shape)
        s[flip, model.QUAT] = -1.0
        Ps = Ps * s[:, :, None] * s[:, None, :]
    x = attitude.normalize(weights @ xs, model.QUAT)
    D = xs - x
    return x, symmetrize(np.tensordot(weights, Ps, axes=1) + (D.T * weights) @ D)


def imm_mix(xs: np.ndarray, Ps: np.ndarray, mu: np.ndarray, Pi: np.ndarray):
    """Bar-Shalom step 1: mixing.  Returns mixed states (r, 16), covariances (r, 16, 16), c_j (r,).

    c_j = sum_i Pi_ij mu_i (predicted model probabilities), mixing weights
    mu_{i|j} = Pi_ij mu_i / c_j.
    """
    c = Pi.T @ mu
    W = (Pi * mu[:, None]) / c[None, :]  # W[i, j] = mu_{i|j}
    x0 = np.empty_like(xs)
    P0 = np.empty_like(Ps)
    for j in range(xs.shape[0]):  # r = 2 models, not a loop over sigma points
        x0[j], P0[j] = imm_combine(xs, Ps, W[:, j])
    return x0, P0, c


def imm_update_probabilities(c: np.ndarray, log_lik: np.ndarray) -> np.ndarray:
    """Bar-Shalom step 4: mu_j = rho_j c_j / sum_i rho_i c_i, from log-likelihoods."""
    log_lik = np.asarray(log_lik, dtype=float)
    w = c * np.exp(log_lik - np.max(log_lik))
    return w / np.sum(w)


def _combine2(xa, xb, Pa, Pb, w):
    return imm_combine(np.stack([xa, xb]), np.stack([Pa, Pb]), w)


def imm_mix_offset(xs, Ps, mu: np.ndarray, Pi: np.ndarray, offset, combine=_combine2):
    """Bar-Shalom step 1 for models with different states: model 1 (n states, no GPS offset) and
    model 2 (n + 2: the offset b of :mod:`estimation.gps_offset`).  Returns ([x1, x2], [P1, P2], c).

    Into model 1 only the common n states are mixed (b does not exist for "GPS good": a jam that
    ends takes its offset with it).  Into model 2, model 1's estimate enters augmented with the
    offset's stationary prior N(0, sigma^2 I) (:func:`estimation.gps_offset.prior`: a jam that begins
    now), model 2's own with its estimated b, and the moments of that mixture are matched on all
    n + 2 states: the states a model lacks enter with their prior, not as zeros with zero variance
    (cf. Granström, Willett & Bar-Shalom 2015 on IMM mixing of unequal state vectors).
    ``combine(xa, xb, Pa, Pb, w)``: the two-model :func:`imm_combine` (the engines pass their backend's,
    :meth:`estimation.steps.NumbaSteps.combine` compiled).
    """
    from estimation.gps_offset import prior

    c = Pi.T @ mu
    W = (Pi * mu[:, None]) / c[None, :]  # W[i, j] = mu_{i|j}
    n = xs[0].shape[0]
    x1, P1 = combine(xs[0], xs[1][:n], Ps[0], Ps[1][:n, :n], W[:, 0])
    xa, Pa = prior(xs[0], Ps[0], offset)
    x2, P2 = combine(xa, xs[1], Pa, Ps[1], W[:, 1])
    return [x1, x2], [P1, P2], c
