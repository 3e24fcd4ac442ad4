"""What a drag-off pulled in before the sequential GPS test fired: undone, and its doubt kept.

The sequential test (:mod:`estimation.gps_monitor`) fires when the mean innovation of the last
``window`` seconds of GPS is inconsistent.  The fixes of that window were assimilated while it was
still consistent: under a drag-off ramp they were biased, and each moved the position (and the
velocity, which the dead reckoning then integrates) towards the spoof.  On the bench's 33 m/s ramp
that is 5-9 m of position and ~2 m/s of velocity, with the filter's sigma still ~2 m: the dead
reckoning that follows starts off its ellipse and drifts further (measured in docs/estimation.md,
"The drag-off ramp: undo at the alarm").

At the alarm the window's fixes are suspects.  In the linear-Gaussian limit a fix k changed the
state by  dx_k = K_k nu_k  and its covariance by  -K_k S_k K_k^T  (eq. 11); removing it takes both
back.  Over the (at most ``window`` s) between the fix and the alarm the state error is carried by
the kinematics of eq. (7): a position change stays, a velocity change dv (NED) adds dv (t_a - t_k)
to the position.  So, per fix, in NED position and velocity (6 components):

    d_k = Phi_k [K_p; R_k K_v] nu_k,    F_k = Phi_k [K_p; R_k K_v] S_k [..]^T Phi_k^T,
    Phi_k = [[I, (t_a - t_k) I], [0, I]]

(K_p, K_v the position and body-velocity rows of the fix's gain, R_k its body->NED rotation), and at
the alarm  x <- x - J sum d_k,  P <- P + J (sum F_k) J^T  with J putting NED position into x_E y_E z_E
and NED velocity into u v w through R_a^T.  Under a drag-off that is the dead reckoning from before
the window with the covariance it had; under a false alarm (<= 0.01 per hour, the test's threshold)
it is the same estimate without ~5 good fixes, with the covariance of having lost them: honest either
way.  For the IMM's model 2 the offset follows the position (b <- b + d_p: the fixes' p + b is kept)
and the doubt enters p and b with opposite signs.

Approximations, stated: the gain is the GPS block's own (P_xy,g S_gg^-1: the instant's other samples,
AHRS, TAS, baro, are nearly uncorrelated with the horizontal position); only position and velocity are
undone (a fix's correction of the attitude, biases and wind is small over one window and enters the
position only at second order in time); the fixes before the window passed consistent windows and
are kept, so a ramp slow enough to stay consistent over each window is not undone (no test can tell
it from the path).  No threshold of its own: the window and the alarm are the test's.

Along the fault only, when the fault's direction is known (the IMM's switch on a fix model 1's gate
refused, :mod:`estimation.engines`): a fault that offsets the fixes along a horizontal direction u (a
jump's, a drag-off's: the refused fix's innovation shows it) biases an earlier fix's innovation by
b_k u and nothing else.  Split the fix into two scalars, a^T nu_k with a perpendicular to u (untouched
by any b_k) and the rest; in the linear-Gaussian limit the fix's update is the sum of their two
uncorrelated updates, and removing the second one leaves exactly the update by a^T nu_k:

    d_k = K_k u (u^T S_k^-1 u)^-1 u^T S_k^-1 nu_k,    F_k = K_k u (u^T S_k^-1 u)^-1 u^T K_k^T

(carried to the alarm by Phi_k as above; identity  S^-1 - a (a^T S a)^-1 a^T = S^-1 u (u^T S^-1 u)^-1
u^T S^-1  for a . u = 0).  Under a drag-off this removes its pull (along u by construction) as the full
undo does; under a jump after good GPS, which pulled nothing in before it, only the earlier fixes'
information along u is given up, and the cross-track half is kept.  And only when the window's fixes
lean towards u (``leaning``: z > 1, the MSE criterion of undoing a correction): a jump's window does
not, and is kept whole (measured in docs/estimation.md, "The rollback at the switch").
"""

from __future__ import annotations

from collections import deque

import numpy as np

from estimation import model


class Rollback:
    """The corrections of the fixes accepted over the last ``window`` s, and their removal at an alarm."""

    def __init__(self, window: float):
        self.window = float(window)
        self._buf: deque = deque()  # (t, K6 (6, 2), nu (2,), S (2, 2), w) per accepted fix, NED position, velocity

    def _prune(self, t: float):
        while self._buf and abs(t - self._buf[0][0]) > self.window + 1e-9:
            self._buf.popleft()

    def record(self, t: float, x: np.ndarray, P_xy: np.ndarray, S: np.ndarray, nu: np.ndarray, gps: slice):
        """An accepted GPS fix at ``t``: its prior state ``x``, cross covariance ``P_xy`` (n, m), innovation
        covariance ``S`` (m, m) and innovation ``nu`` (m,) of the stacked vector; ``gps`` its rows."""
        self._prune(t)
        Sg = S[gps, gps]
        K = np.linalg.solve(Sg, P_xy[:, gps].T).T  # (n, 2): the fix's own gain
        R = model.rotation_body_to_ned(x[model.QUAT])
        # the body velocity's correction in NED; with the velocity-error states a fix also corrects dv, which is
        # not undone: it decays with its own tau (undone through V instead it would become a lasting opposite
        # bias, since V does not decay; undoing it exactly needs its own rows, carried by tau (1 - phi): not done)
        K6 = np.vstack([K[model.POS], R @ K[model.VEL]])
        self._buf.append((float(t), K6, np.array(nu[gps], dtype=float), Sg.copy(), 1.0))

    def weigh_last(self, t: float, w: float):
        """The fix recorded at ``t`` reached the estimate with weight ``w`` (the IMM: model 1's posterior
        probability, its share in the mixed and combined estimates): its d and F scaled by ``w``."""
        if self._buf and self._buf[-1][0] == t:
            self._buf[-1] = self._buf[-1][:4] + (w,)

    def take(self, t: float, since: float | None = None, along: np.ndarray | None = None):
        """(d (6,), F (6, 6)): the corrections of the window before ``since`` (default ``t``) carried to ``t``
        (then forgotten), or None; with ``along`` (a horizontal NED direction, 2,) only their part along it
        (the module doc), and None unless they lean towards it (``leaning``)."""
        self._prune(t if since is None else since)
        buf = list(self._buf)
        self._buf.clear()
        if not buf or (along is not None and leaning(buf, along) <= 1.0):
            return None
        d, F = np.zeros(6), np.zeros((6, 6))
        for tk, K6, nu, S, w in buf:
            if along is None:
                dk, Fk = K6 @ nu, K6 @ S @ K6.T
            else:
                Si_u = np.linalg.solve(S, along)
                Ku = K6 @ along
                dk, Fk = Ku * (Si_u @ nu) / (along @ Si_u), np.outer(Ku, Ku) / (along @ Si_u)
            Phi = np.eye(6)
            Phi[0:3, 3:6] = (t - tk) * np.eye(3)
            d += w * (Phi @ dk)
            F += w * (Phi @ Fk @ Phi.T)
        return d, F


def leaning(buf, along: np.ndarray) -> float:
    """z of the window's fixes along ``along``: their common bias along it by generalised least squares over
    its standard error, sum_k u^T S_k^-1 nu_k / sqrt(sum_k u^T S_k^-1 u) (N(0, 1) for good fixes: a filter's
    innovations are white).  Undoing a correction trades its bias for its noise; the trade lowers the mean
    squared error iff the bias exceeds the noise (non-centrality > 1, the pretest estimator's MSE criterion),
    so the rollback along u runs iff z > 1 (one-sided: a fault along u pulls the fixes towards +u)."""
    num = sum(float(np.linalg.solve(S, along) @ nu) for _, _, nu, S, _ in buf)
    info = sum(float(np.linalg.solve(S, along) @ along) for _, _, _, S, _ in buf)
    return num / np.sqrt(info)


def undo(x: np.ndarray, P: np.ndarray, d: np.ndarray, F: np.ndarray):
    """New (x, P): the corrections ``d`` removed and their covariance ``F`` added (see the module doc);
    the IMM's model 2 (the offset states last: 20 states, or 23 with the velocity-error states) keeps p + b: its
    offset b takes the horizontal position change.  The velocity-error states dv keep their corrections (record)."""
    n = x.shape[0]
    R = model.rotation_body_to_ned(x[model.QUAT])
    G = np.zeros((n, 6))
    G[model.POS, 0:3] = -np.eye(3)
    G[model.VEL, 3:6] = -R.T
    if n in (model.N_STATE_OFFSET, model.N_STATE_VERR + 2):
        G[n - 2:n, 0:2] = np.eye(2)
    x = x + G @ d
    P = P + G @ F @ G.T
    return x, 0.5 * (P + P.T)
