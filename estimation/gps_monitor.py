"""Sequential GPS consistency test: the mean of the recent GPS innovations against its covariance.

The per-sample gate (:mod:`estimation.gating`) lets a slow drag-off through: a filter that
follows a 100 m ramp over 3 s sees each fix only 8-15 m off its prediction (normalised
innovation d^2 ~ 10, under the 5-sigma gate of 28.7), but always on the same side.  For a
consistent filter the innovations nu_k (eq. 12) are white with covariances S_k, so their sum
over a window is N(0, sum S_k) and

    T = (sum nu_k)^T (sum S_k)^-1 (sum nu_k)  ~  chi2_2                       (mean-innovation test)

while a bias b on every sample grows T like N b^T S^-1 b (N samples).  The test runs on every GPS
epoch over the samples of the last ``window`` seconds that passed the per-sample gate (a gated
outlier is already handled and must not veto the good fixes after it); a fix is accepted only
when T stays under the threshold, else it is rejected like a gated sample (counted, not
assimilated, and for the IMM evidence against model 1).

Threshold: the chi-square quantile with the innovation gate's tail alpha = 2 (1 - Phi(n_sigma))
(5 sigma: alpha = 5.7e-7, T <= 28.7 for 2 dof).  One test per GPS epoch at 5 Hz is 18 000 tests
an hour; by the union bound the false alarms of a consistent filter are <= 18 000 alpha = 0.010
per hour (overlapping windows only lower it).

Window (``SensorSpecs.gps_consistency_window``, 1 s): the innovations of the aided filter stay
white only as long as its dead-reckoned displacement error stays below the GPS noise: an aided
speed error of 1-3 m/s (TAS, IMU and the last fixes) moves the position 1-3 m in 1 s, the GPS
sigma (2.5 m).  Over longer windows the unmodelled wind (4.5 m/s along-track) correlates them.
The window is also the test's memory: once GPS is consistent again the old biased innovations
leave it within ``window`` seconds, so recovery costs at most 1 s (the bar is 5 s).

Rejected fixes keep entering the window (against the dead-reckoned prediction, whose covariance
grows honestly), so a held offset stays rejected while it is larger than ~sqrt(threshold / N)
sigma of that prediction, and a fix back on the path clears the alarm.  The window works on
time stamps, so it is the same forward and backward; it is pure Python on the backend's nu and S,
so numpy and numba decide alike.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from estimation.gating import block_nis, gate_threshold
from estimation.gps_rollback import Rollback


class ConsistencyWindow:
    """Ring buffer of (t, nu, S) over the last ``window`` seconds, the mean-innovation test and its state.

    The test is enforced once a window of at least half its length has been consistent (the
    start of a run may carry an initial transient); from then on a fix is accepted only if the
    window stays consistent, and once it fires the alarm holds while the window (fed with the
    rejected fixes too, against the dead-reckoned prediction) is inconsistent.  A fix the
    per-sample gate rejects empties the window: the next fix the gate passes starts a new one,
    so a held offset must also be consistent in the mean to be re-accepted.  Re-acquisition
    (no fix accepted for longer than ``window``, i.e. a prediction dead-reckoned beyond the time
    over which the innovations stay white; once enforced) accepts again only when the window
    spans half its length and is consistent: judged alone, the first fix of a fresh window has
    T = its own d^2, the gate itself, and a jam 5 sigma of a grown dead-reckoned covariance off was taken back
    (measured on the held-out 11-gate race, seed 44: a 55 m jam re-accepted at 4 sigma, 53-78 m off
    after it); with 4 fixes (5 Hz) the mean must be within sqrt(28.7 / 4) = 2.7 per-fix sigma.
    """

    def __init__(self, window: float, n_sigma: float, dof: int = 2):
        if not (np.isfinite(window) and window > 0):
            raise ValueError(f"the GPS consistency window must be a positive number of seconds, got {window!r}")
        self.window = float(window)
        self.threshold = gate_threshold(n_sigma, dof)
        self.enforced = False
        self.inconsistent = False  # the last fix's window was inconsistent (an alarm, not re-acquisition)
        self.last_T = 0.0  # the last fix's window statistic T
        self.rollback = Rollback(self.window)  # the accepted fixes' corrections, undone at an alarm
        self._last_ok = -np.inf  # stamp of the last accepted fix
        self._buf: deque = deque()

    def statistic(self, t: float, nu: np.ndarray, S: np.ndarray) -> float:
        """T of the window ending at ``t`` with this sample added (the sample is kept).

        Cov(sum nu) = sum S_k, exact for the white innovations of fixes that were assimilated.  For
        fixes that were not (against a dead-reckoned prediction) the shared prediction error makes
        the true covariance larger (up to N^2 P + N R); ignoring that is the stated conservative
        choice: a held offset is re-accepted only once its mean is within sqrt(threshold / N) of
        the per-fix sigma (~2.2 sigma for 6 fixes), not at 5 sigma of the grown covariance.
        """
        self._buf.append((float(t), np.array(nu, dtype=float), np.array(S, dtype=float)))
        while abs(t - self._buf[0][0]) > self.window + 1e-9:
            self._buf.popleft()
        s_nu = sum(b[1] for b in self._buf)
        s_S = sum(b[2] for b in self._buf)
        return block_nis(s_nu, s_S)

    def accept(self, t: float, nu: np.ndarray, S: np.ndarray, gate_passed: bool) -> bool:
        """Decision on one GPS fix (``gate_passed``: the per-sample gate's verdict); True = assimilate."""
        self.inconsistent = False
        if not gate_passed:
            self._buf.clear()
            return False
        self.last_T = self.statistic(t, nu, S)
        consistent = self.last_T <= self.threshold
        self.inconsistent = self.enforced and not consistent
        spans = abs(t - self._buf[0][0]) >= 0.5 * self.window
        ok = consistent or not self.enforced
        if self.enforced and abs(t - self._last_ok) > self.window:  # re-acquisition after dead reckoning
            ok = consistent and spans
        if consistent and spans:
            self.enforced = True
        if ok:
            self._last_ok = float(t)
        return ok


    def dead_reckon(self):
        """GPS stopped being trusted (a rollback, estimation.gps_rollback): the next fix is re-acquisition."""
        self._last_ok = -np.inf


def make_window(cfg) -> ConsistencyWindow | None:
    """The test of a filter configuration (None: off, e.g. the paper's filters or without a gate)."""
    if cfg.gps_window is None or cfg.gate_sigma is None:
        return None
    return ConsistencyWindow(cfg.gps_window, cfg.gate_sigma)
