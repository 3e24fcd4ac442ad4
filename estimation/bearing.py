"""Bearing measurement of a known pylon: the camera's rays to its base and top (beyond the paper).

A pylon of a gate is a georeferenced vertical segment: base ``p_b`` on the water (down = 0) and top
``p_t`` (down = -H), NED.  Every frame in which the vision stage detects it and knows which gate and
pylon it is measures the unit rays from the camera to both ends.  The prediction from the state
(position x_E y_E z_E, attitude e) and the camera given as data (mounting rotation camera -> body
``R_cb``, lever arm ``l`` in body axes, both from the pipeline's camera model) is, for one end p,

    d_cam = R_cb^T (R_B^NED(e)^T (p - x_E) - l)            (the camera's pinhole geometry; cf. eq. 9)

Measurement chart, wrap-around and sign safe: the measured ray ``b0`` (camera frame) is completed to an
orthonormal basis ``B = [b1; b2; b0]`` and the prediction is expressed by its gnomonic (tangent-plane)
coordinates about the measured ray,

    h = [b1 . d / b0 . d,  b2 . d / b0 . d]                  (0 for a perfect prediction)

so the measured value is always 0, there is no angle to wrap, no +-pi, and the map is smooth for
every prediction within 90 deg of the measured ray (a sigma point behind it is clamped to a large
finite value, which the innovation gate rejects).  Near the measured ray the coordinates are angles
[rad]: R is the angular covariance of the two ray ends (4 x 4: base then top), built by the caller
from the detector's pixel covariance through the lens Jacobian (docs/estimation.md "Bearings").

Per sample the stream carries ``params (27,)``: ``M_base = B_base R_cb^T`` (9, row-major),
``M_top`` (9), ``p_base`` (3), ``p_top`` (3), ``l`` (3), so that ``d' = M (R^T (p - x_E) - l)`` gives
the chart coordinates directly.  The same function is compiled for the numba backend
(:data:`MODEL`, the declared model named "bearing",
:data:`estimation.fastukf.COMPILED`); both are unscented like TAS (sigma points through h).
"""

from __future__ import annotations

import numpy as np

from estimation import model
from estimation.measurement_models import nonlinear

try:  # the compiled twin of h_bearing for the numba backend (estimation.fastukf_kernels)
    import numba

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is installed in this project's environment
    AVAILABLE = False

DIM = 4  # base (2) and top (2) chart coordinates
N_PARAMS = 27
_MIN_DEPTH = 1e-3  # b0 . d below this (the prediction ~90 deg off the measured ray or behind): clamped
_FAR = 1e3  # chart value of such a prediction [rad-equivalent]: far outside any gate


def ray_basis(ray: np.ndarray) -> np.ndarray:
    """Orthonormal bases (..., 3, 3), rows b1 b2 b0 with b0 = the unit ray (..., 3).

    b1 = ref x b0 normalised, b2 = b0 x b1, with ref the coordinate axis least aligned with the ray
    (never within 54.7 deg of it: no degenerate cross product for any ray)."""
    b0 = np.asarray(ray, dtype=float)
    b0 = b0 / np.linalg.norm(b0, axis=-1, keepdims=True)
    ref = np.eye(3)[np.argmin(np.abs(b0), axis=-1)]
    b1 = np.cross(ref, b0)
    b1 /= np.linalg.norm(b1, axis=-1, keepdims=True)
    b2 = np.cross(b0, b1)
    return np.stack([b1, b2, b0], axis=-2)


def bearing_params(ray_base, ray_top, p_base, p_top, rotation, lever_arm) -> np.ndarray:
    """Per-sample parameters (n, 27) from measured unit rays (n, 3) in the camera frame, the pylon ends
    (n, 3) NED, the mounting ``rotation`` camera -> body (3, 3) and the lever arm (3,) [m, body]."""
    rb, rt = np.atleast_2d(ray_base), np.atleast_2d(ray_top)
    n = rb.shape[0]
    r_cb = np.asarray(rotation, dtype=float)
    m_b = ray_basis(rb) @ r_cb.T
    m_t = ray_basis(rt) @ r_cb.T
    lever = np.broadcast_to(np.asarray(lever_arm, dtype=float), (n, 3))
    return np.concatenate([m_b.reshape(n, 9), m_t.reshape(n, 9), np.broadcast_to(p_base, (n, 3)),
                           np.broadcast_to(p_top, (n, 3)), lever], axis=1)


def _chart(d: np.ndarray) -> np.ndarray:
    depth = d[..., 2]
    ok = depth > _MIN_DEPTH
    safe = np.where(ok, depth, 1.0)
    out = d[..., :2] / safe[..., None]
    return np.where(ok[..., None], out, _FAR)


def h_bearing(x: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Chart coordinates (..., 4) of the predicted rays to the pylon's base and top for states x (..., n)."""
    pr = np.asarray(params, dtype=float)
    r = model.rotation_body_to_ned(x[..., model.QUAT])  # body -> NED (the quaternion as it is, like h_tas)
    lever = pr[24:27]
    out = []
    for m0, p0 in ((0, 18), (9, 21)):
        rel = pr[p0:p0 + 3] - x[..., model.POS]  # NED, CG -> pylon end
        body = np.einsum("...ji,...j->...i", r, rel) - lever  # R^T (p - x_E) - l
        d = body @ pr[m0:m0 + 9].reshape(3, 3).T
        out.append(_chart(d))
    return np.concatenate(out, axis=-1)


def bearing_stream(times, params, R, name: str = "bearing", R_gate=None):
    """Stream of bearing samples: ``params (n, 27)`` (:func:`bearing_params`), ``R (n, 4, 4)`` [rad^2];
    ``R_gate (n, 4, 4)`` or None: what the gate judges a sample by (MeasurementStream.R_gate)."""
    from estimation.measurements import MeasurementStream

    params = np.asarray(params, dtype=float)
    if params.ndim != 2 or params.shape[1] != N_PARAMS:
        raise ValueError(f"stream {name!r}: params must have shape (n, {N_PARAMS}), got {params.shape}")
    n = params.shape[0]
    return MeasurementStream(name, times, np.zeros((n, DIM)), R, MODEL, params=params, R_gate=R_gate)


# the declared model (estimation.measurement_models): nonlinear, compiled twin bearing_point below
MODEL = nonlinear("bearing", h_bearing, DIM, doc=h_bearing.__doc__)


if AVAILABLE:

    @numba.njit(cache=True, fastmath=True, nogil=True, error_model="numpy")
    def bearing_point(X, pr, out, o):
        """h_bearing of one state X (n,) with parameters pr (27,) into out[o:o + 4] (the compiled twin)."""
        e0, e1, e2, e3 = X[3], X[4], X[5], X[6]
        r00, r01, r02 = e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3, 2.0 * (e1 * e2 - e0 * e3), 2.0 * (e1 * e3 + e0 * e2)
        r10, r11, r12 = 2.0 * (e1 * e2 + e0 * e3), e0 * e0 - e1 * e1 + e2 * e2 - e3 * e3, 2.0 * (e2 * e3 - e0 * e1)
        r20, r21, r22 = 2.0 * (e1 * e3 - e0 * e2), 2.0 * (e2 * e3 + e0 * e1), e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3
        for end in range(2):
            m0 = 9 * end
            p0 = 18 + 3 * end
            a, b, c = pr[p0] - X[7], pr[p0 + 1] - X[8], pr[p0 + 2] - X[9]
            bx = r00 * a + r10 * b + r20 * c - pr[24]  # R^T (p - x_E) - l
            by = r01 * a + r11 * b + r21 * c - pr[25]
            bz = r02 * a + r12 * b + r22 * c - pr[26]
            d0 = pr[m0] * bx + pr[m0 + 1] * by + pr[m0 + 2] * bz
            d1 = pr[m0 + 3] * bx + pr[m0 + 4] * by + pr[m0 + 5] * bz
            d2 = pr[m0 + 6] * bx + pr[m0 + 7] * by + pr[m0 + 8] * bz
            if d2 > _MIN_DEPTH:
                out[o + 2 * end] = d0 / d2
                out[o + 2 * end + 1] = d1 / d2
            else:
                out[o + 2 * end] = _FAR
                out[o + 2 * end + 1] = _FAR
