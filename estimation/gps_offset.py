"""The GPS position offset of the IMM's model 2 (robust profile): two states b = [b_N, b_E] [m].

Model 2 ("GPS jammed or spoofed") says the receiver reports p + b + white noise, where the offset b
is a first-order Gauss-Markov process of standard deviation ``sigma`` per axis and correlation time
``tau`` (``GpsOffset``; both from the jamming budget of the sensor specs, docs/estimation.md, "GPS
offset states").  Model 1 ("GPS good") has no offset: h = p.  The states are appended to model 2's
filter state only (``estimation.model.OFFSET``, 18 + 2 = 20 states); no result carries them.

Why a state and not a noise level: a jamming or spoofing offset is a slowly varying bias, not white
noise.  Assimilated as white noise of any size, a bias of 100 m pulls the path (by a fraction of it
per fix, which adds up over the fixes of a window); estimated as a state it is absorbed by b, and
the jammed GPS informs the path only through what the Gauss-Markov process cannot explain: its
increments at the level of b's random walk (``sigma sqrt(2 dt / tau)`` per step).  The path then
comes from the IMU, the airspeed with the wind states, the baro and the camera fixes, whose h = p
in both models.

Propagation (exact for a linear Gauss-Markov state that no other state's derivative depends on):
the UKF forecast treats b like the biases of eq. (8) (zero derivative, no Q2), then
:func:`propagate` applies ``b <- phi b + w`` with ``phi = exp(-|dt| / tau)`` and ``var(w) = sigma^2
(1 - phi^2)`` to the mean, the covariance rows and columns of b.  Backward in time (the smoother's
backward filter, dt < 0) the stationary process has the same statistics, hence ``|dt|``.

Measurement (exact for the unscented transform, whatever its sigma points: h_2(x) = h_1(x) + A x is
h_1 plus a linear term, whose moments under N(x, P) are exact): :func:`add_offset` turns model 1's
predicted GPS (y_hat, P_yy, P_xy of h = p over the 20 states) into model 2's.
"""

from __future__ import annotations

import numpy as np

from estimation import model
from estimation.gauss_markov import GaussMarkov


class GpsOffset(GaussMarkov):
    """First-order Gauss-Markov offset: ``sigma`` [m] per axis (stationary), ``tau`` [s] correlation time."""

    WHAT = "GPS offset"


def prior(x: np.ndarray, P: np.ndarray, off: GpsOffset, b=None):
    """(x, P) of an n-state estimate augmented with an offset prior, uncorrelated with x.

    ``b`` None: the stationary N(0, sigma^2 I): what a model-1 estimate (no offset) contributes to
    model 2 when the IMM mixes (a jam that begins now has an offset drawn from the budget), and what
    model 2 starts from.  ``b`` = (mean (2,), cov (2, 2)): a given prior (the smoother's backward
    filter, :func:`backward_prior`).
    """
    n = x.shape[-1]
    xa = np.zeros(n + 2)
    xa[:n] = x
    Pa = np.zeros((n + 2, n + 2))
    Pa[:n, :n] = P
    if b is None:
        Pa[n:, n:] = off.variance * np.eye(2)
    else:
        xa[n:], Pa[n:, n:] = b
    return xa, Pa


def backward_prior(b_end, P_pos_end):
    """Offset prior of the smoother's backward model 2 from the forward's final offset estimate.

    A flight that ends inside a jam gives the backward filter no absolute reference: from a diffuse
    prior its model 1 (h = p, tight R) fits the jammed GPS as well as model 2 and, its R being
    tighter, wins; it then locks onto the jam and rejects the good GPS before it.  What decides is
    the forward filter's estimate of the offset.  It is handed over as a prior of b with the
    forward's own offset covariance plus its final horizontal position covariance: the forward's
    b came from its position and the GPS (b = y - p), so the backward position it implies,
    y - b, is at least as uncertain as the forward's and the fusion counts the forward's position
    information at most twice, at the last sample, fading as the backward filter collects its own.
    ``b_end`` = (mean (2,), cov (2, 2)); ``P_pos_end`` (2, 2).
    """
    mean, cov = b_end
    return np.array(mean, dtype=float), np.array(cov, dtype=float) + np.asarray(P_pos_end, dtype=float)


def propagate(x: np.ndarray, P: np.ndarray, dt: float, off: GpsOffset):
    """b <- phi b + w over a step of dt s (either sign): phi = exp(-|dt| / tau), var(w) = sigma^2 (1 - phi^2)."""
    phi = float(np.exp(-abs(dt) / off.tau))
    x = x.copy()
    P = P.copy()
    x[model.OFFSET] *= phi
    P[model.OFFSET, :] *= phi
    P[:, model.OFFSET] *= phi
    P[model.OFFSET, model.OFFSET] += off.variance * (1.0 - phi * phi) * np.eye(2)
    return x, P


def add_offset(x, P, y_hat, P_yy0, P_xy, gps: slice):
    """Model 2's GPS prediction h = p + b from h = p (``gps``: the GPS rows of the stacked measurement).

    With A the (m, 20) matrix that puts b into the GPS rows: y_hat + A x, P_yy + A P_xy + (A P_xy)^T +
    A P A^T, P_xy + P A^T (P_yy without R).  Returns new arrays.
    """
    b = model.OFFSET
    y_hat, P_yy, P_xy2 = y_hat.copy(), P_yy0.copy(), P_xy.copy()
    y_hat[gps] += x[b]
    AP_xy = P_xy[b, :]  # (2, m): rows of A P_xy (model 1's cross-covariance)
    P_yy[gps, :] += AP_xy
    P_yy[:, gps] += AP_xy.T
    P_yy[gps, gps] += P[b, b]
    P_xy2[:, gps] += P[:, b]
    return y_hat, P_yy, P_xy2
