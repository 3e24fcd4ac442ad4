"""The numba kernels of :mod:`estimation.fastukf`: Cholesky, RK4 forecast of the augmented
sigma points, measurement forecast and data assimilation for the sensors of eq. (9).

Defined only when numba is installed (``AVAILABLE``); :mod:`estimation.fastukf` wraps them.
"""

from __future__ import annotations

import numpy as np

try:  # optional accelerator
    import numba

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is installed in this project's environment
    AVAILABLE = False

if AVAILABLE:
    from estimation.bearing import bearing_point
    from estimation.model import derivative_terms

    _jit = numba.njit(cache=True, fastmath=True, nogil=True, error_model="numpy")

    @_jit
    def cholesky(A, L):
        """Lower Cholesky of A into L; False if A is not positive definite."""
        n = A.shape[0]
        for j in range(n):
            s = A[j, j]
            for k in range(j):
                s -= L[j, k] * L[j, k]
            if not s > 0.0:
                return False
            d = np.sqrt(s)
            L[j, j] = d
            for i in range(j + 1, n):
                t = A[i, j]
                for k in range(j):
                    t -= L[i, k] * L[j, k]
                L[i, j] = t / d
            for i in range(j):
                L[i, j] = 0.0
        return True

    @_jit
    def _derivative(X, um, W, g, out):
        """eq. (7)-(8) for all sigma points, structure of arrays X (16, npts), W (6, npts):
        estimation.model.derivative_terms per point (numba's cache tracks this file only: after editing model.py's
        dynamics delete estimation/__pycache__/*.nbi, *.nbc)."""
        npts = X.shape[1]
        for p in range(npts):
            ax = um[0] - X[10, p] - W[0, p]
            ay = um[1] - X[11, p] - W[1, p]
            az = um[2] - X[12, p] - W[2, p]
            pp = um[3] - X[13, p] - W[3, p]
            q = um[4] - X[14, p] - W[4, p]
            r = um[5] - X[15, p] - W[5, p]
            (out[0, p], out[1, p], out[2, p], out[3, p], out[4, p], out[5, p], out[6, p], out[7, p], out[8, p],
             out[9, p]) = derivative_terms(X[0, p], X[1, p], X[2, p], X[3, p], X[4, p], X[5, p], X[6, p], ax, ay, az,
                                           pp, q, r, g)  # eq. (7): estimation.model's one definition

    @_jit
    def forecast_kernel(x, S, SQ1, c1, Q2, q2s, u0, u1, dt, wm, wc, c, centre, normalize, g):
        """eq. (10), state part: augmented sigma points of N([x, 0], blockdiag(S S^T, c1^2 SQ1 SQ1^T)),
        RK4 with linear input interpolation (estimation.model.rk4_step), mean, covariance + q2s Q2.
        n = 16, 18 or 21 states (the wind and velocity-error rows, like the bias rows, have zero derivative; the
        velocity error's own step follows the forecast: estimation.velocity_error)."""
        n = x.shape[0]
        m = SQ1.shape[0]
        na = n + m
        npts = 2 * na + (1 if centre else 0)
        off = 1 if centre else 0
        umid = 0.5 * (u0 + u1)
        X = np.empty((n, npts))
        W = np.zeros((6, npts))
        for i in range(n):
            for p in range(npts):
                X[i, p] = x[i]
        for col in range(na):
            for i in range(n if col < n else 0):
                X[i, off + col] += c * S[i, col]
                X[i, off + na + col] -= c * S[i, col]
            if col >= n:
                for i in range(m):
                    W[i, off + col] = c * c1 * SQ1[i, col - n]
                    W[i, off + na + col] = -c * c1 * SQ1[i, col - n]
        k1 = np.empty((10, npts))  # the 10 rows of eq. (7); bias (and wind) rows have zero derivative: eq. (8)
        k2 = np.empty((10, npts))
        k3 = np.empty((10, npts))
        k4 = np.empty((10, npts))
        Xt = np.empty((n, npts))
        _derivative(X, u0, W, g, k1)
        for i in range(10):
            for p in range(npts):
                Xt[i, p] = X[i, p] + 0.5 * dt * k1[i, p]
        for i in range(10, n):
            for p in range(npts):
                Xt[i, p] = X[i, p]
        _derivative(Xt, umid, W, g, k2)
        for i in range(10):
            for p in range(npts):
                Xt[i, p] = X[i, p] + 0.5 * dt * k2[i, p]
        _derivative(Xt, umid, W, g, k3)
        for i in range(10):
            for p in range(npts):
                Xt[i, p] = X[i, p] + dt * k3[i, p]
        _derivative(Xt, u1, W, g, k4)
        for i in range(10):
            for p in range(npts):
                X[i, p] += dt / 6.0 * (k1[i, p] + 2.0 * k2[i, p] + 2.0 * k3[i, p] + k4[i, p])
        for p in range(npts):
            qn = np.sqrt(X[3, p] ** 2 + X[4, p] ** 2 + X[5, p] ** 2 + X[6, p] ** 2)
            for i in range(3, 7):
                X[i, p] /= qn
        xm = np.zeros(n)
        for i in range(n):
            s = 0.0
            for p in range(npts):
                s += wm[p] * X[i, p]
            xm[i] = s
        if normalize:
            qn = np.sqrt(xm[3] ** 2 + xm[4] ** 2 + xm[5] ** 2 + xm[6] ** 2)
            for i in range(3, 7):
                xm[i] /= qn
        for i in range(n):
            for p in range(npts):
                X[i, p] -= xm[i]
        Dw = np.empty((n, npts))
        for i in range(n):
            for p in range(npts):
                Dw[i, p] = wc[p] * X[i, p]
        P = np.empty((n, n))
        for i in range(n):
            for j in range(i + 1):
                s = 0.0
                for p in range(npts):
                    s += Dw[i, p] * X[j, p]
                v = s + 0.5 * q2s * (Q2[i, j] + Q2[j, i])
                P[i, j] = v
                P[j, i] = v
        return xm, P


    @_jit
    def _tas(X, wind):
        """h_tas of one point X (n,): |V| or, with the wind states, |V - R^T [w_N, w_E, 0]|, with the velocity-error
        states (n = 21, or 23 with model 2's offset) |V - R^T [w_N - dv_N, w_E - dv_E, -dv_D]| (estimation.model)."""
        v0, v1, v2 = X[0], X[1], X[2]
        if wind:
            e0, e1, e2, e3 = X[3], X[4], X[5], X[6]
            wn, we, wd = X[16], X[17], 0.0
            n = X.shape[0]
            if n == 21 or n == 23:
                wn -= X[18]
                we -= X[19]
                wd = -X[20]
            v0 -= (wn * (e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3) + we * 2.0 * (e1 * e2 + e0 * e3)
                   + wd * 2.0 * (e1 * e3 - e0 * e2))
            v1 -= (wn * 2.0 * (e1 * e2 - e0 * e3) + we * (e0 * e0 - e1 * e1 + e2 * e2 - e3 * e3)
                   + wd * 2.0 * (e2 * e3 + e0 * e1))
            v2 -= (wn * 2.0 * (e1 * e3 + e0 * e2) + we * 2.0 * (e2 * e3 - e0 * e1)
                   + wd * (e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3))
        return np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)

    @_jit
    def _nonlinear(X, codes, params, wind, out):
        """The nonlinear blocks ``codes`` (estimation.fastukf.COMPILED: 0 TAS, 1 bearing; in row order) of one
        point X into out; the bearings take the rows of ``params`` in order."""
        o = 0
        b = 0
        for code in codes:
            if code == 0:
                out[o] = _tas(X, wind)
                o += 1
            else:
                bearing_point(X, params[b], out, o)
                b += 1
                o += 4

    @_jit
    def measure_kernel(x, P, S, sel, sgn, codes, m, wm, wc, c, centre, params):
        """y_hat, P_yy (without R), P_xy under N(x, P) of the measurement vector whose row a selects state
        ``sel[a]`` with sign ``sgn[a]`` (linear rows, estimation.measurement_models) or is nonlinear
        (``sel[a] = -1``: the blocks ``codes`` of :func:`_nonlinear`, in row order).

        Same numbers as the sigma-point transform of estimation.ukf.predict_measurements, computed
        as the UT is for these functions: exact moments for the linear rows (P_xy column = +-P[:, s],
        P_yy = +-P[s, s']), the cubature points of S (S S^T = P) only for the nonlinear rows, all of
        them on the same points (TAS: :func:`_tas`; bearings: estimation.bearing.bearing_point with
        their ``params`` rows, in order).
        """
        n = x.shape[0]
        wind = n >= 18  # the wind states (and the IMM model 2's GPS offsets after them)
        y_hat = np.empty(m)
        P_xy = np.empty((n, m))
        P_yy = np.empty((m, m))
        nl = 0
        for a in range(m):
            if sel[a] >= 0:
                y_hat[a] = sgn[a] * x[sel[a]]
                for i in range(n):
                    P_xy[i, a] = sgn[a] * P[i, sel[a]]
            else:
                nl += 1
        if nl > 0:
            rows = np.empty(nl, dtype=np.int64)
            k = 0
            for a in range(m):
                if sel[a] < 0:
                    rows[k] = a
                    k += 1
            # sigma points x +- c S[:, col] (and the centre for the unscented rule)
            npts = 2 * n + (1 if centre else 0)
            Y = np.empty((npts, nl))
            Xp = np.empty(n)
            tas_only = codes.shape[0] == 1 and codes[0] == 0  # the common row: _tas called directly, no dispatch
            for pt in range(npts):
                if centre and pt == 0:
                    if tas_only:
                        Y[pt, 0] = _tas(x, wind)
                    else:
                        _nonlinear(x, codes, params, wind, Y[pt])
                    continue
                col = pt - (1 if centre else 0)
                sign = 1.0
                if col >= n:
                    col -= n
                    sign = -1.0
                for i in range(n):
                    Xp[i] = x[i] + sign * c * S[i, col]
                if tas_only:
                    Y[pt, 0] = _tas(Xp, wind)
                else:
                    _nonlinear(Xp, codes, params, wind, Y[pt])
            ym = np.zeros(nl)
            for pt in range(npts):
                for k in range(nl):
                    ym[k] += wm[pt] * Y[pt, k]
            for k in range(nl):
                y_hat[rows[k]] = ym[k]
                for i in range(n):
                    P_xy[i, rows[k]] = 0.0
                for q in range(nl):
                    P_yy[rows[k], rows[q]] = 0.0
            for pt in range(npts):
                for k in range(nl):
                    Y[pt, k] -= ym[k]
                for k in range(nl):
                    for q in range(nl):
                        P_yy[rows[k], rows[q]] += wc[pt] * Y[pt, k] * Y[pt, q]
                if centre and pt == 0:
                    continue
                col = pt - (1 if centre else 0)
                sign = 1.0
                if col >= n:
                    col -= n
                    sign = -1.0
                for k in range(nl):
                    f = wc[pt] * Y[pt, k] * sign * c
                    for i in range(n):
                        P_xy[i, rows[k]] += f * S[i, col]
        for a in range(m):
            for b in range(m):
                if sel[a] >= 0:
                    P_yy[a, b] = sgn[a] * P_xy[sel[a], b]
                elif sel[b] >= 0:
                    P_yy[a, b] = sgn[b] * P_xy[sel[b], a]
        return y_hat, P_yy, P_xy

    @_jit
    def assimilate_kernel(x_pred, P_pred, nu, P_yy, P_xy, L, normalize):
        """K = P_xy P_yy^-1 via the Cholesky factor L of P_yy; x = x + K nu; P = P - K P_yy K^T."""
        n = x_pred.shape[0]
        m = nu.shape[0]
        # solve P_yy K^T = P_xy^T: forward then backward substitution, one column of K^T per state
        KT = np.empty((m, n))
        for col in range(n):
            for i in range(m):
                s = P_xy[col, i]
                for k in range(i):
                    s -= L[i, k] * KT[k, col]
                KT[i, col] = s / L[i, i]
            for i in range(m - 1, -1, -1):
                s = KT[i, col]
                for k in range(i + 1, m):
                    s -= L[k, i] * KT[k, col]
                KT[i, col] = s / L[i, i]
        x = x_pred.copy()
        for i in range(n):
            for k in range(m):
                x[i] += KT[k, i] * nu[k]
        if normalize:
            qn = np.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2 + x[6] ** 2)
            for i in range(3, 7):
                x[i] /= qn
        # K P_yy K^T = K P_xy^T (since K P_yy = P_xy), symmetric: lower triangle, mirrored
        P = np.empty((n, n))
        for i in range(n):
            for j in range(i + 1):
                s = 0.0
                for k in range(m):
                    s += KT[k, i] * P_xy[j, k]
                v = 0.5 * (P_pred[i, j] + P_pred[j, i]) - s
                P[i, j] = v
                P[j, i] = v
        return x, P

    @_jit
    def update_kernel(x, P, y, R, sel, sgn, codes, quat, m, wm, wc, c, centre, normalize, params):
        """Fused eq. (10) measurement part + eq. (11): returns x, P, nu, P_yy, ok (False: P or P_yy not PD).
        Rows as :func:`measure_kernel`; ``quat``: first rows of the quaternion blocks."""
        n = x.shape[0]
        L = np.empty((n, n))
        if codes.shape[0] > 0 and not cholesky(P, L):
            return x, P, y, R, y, False
        y_hat, P_yy, P_xy = measure_kernel(x, P, L, sel, sgn, codes, m, wm, wc, c, centre, params)
        yy = y.copy()
        for o in quat:  # q and -q: align the AHRS quaternion with its prediction
            d = yy[o] * y_hat[o] + yy[o + 1] * y_hat[o + 1] + yy[o + 2] * y_hat[o + 2] + yy[o + 3] * y_hat[o + 3]
            if d < 0.0:
                for i in range(4):
                    yy[o + i] = -yy[o + i]
        for i in range(m):
            for j in range(m):
                P_yy[i, j] += R[i, j]
        Ly = np.empty((m, m))
        if not cholesky(P_yy, Ly):
            return x, P, y, R, y, False
        nu = yy - y_hat  # eq. (12)
        xn, Pn = assimilate_kernel(x, P, nu, P_yy, P_xy, Ly, normalize)
        return xn, Pn, nu, P_yy, y_hat, True

    @_jit
    def quadratic_logdet_kernel(nu, S):
        """(ok, nu^T S^-1 nu, log det S) of the symmetrised S through its Cholesky factor (ok False: not PD)."""
        m = nu.shape[0]
        A = np.empty((m, m))
        for i in range(m):
            for j in range(m):
                A[i, j] = 0.5 * (S[i, j] + S[j, i])
        L = np.empty((m, m))
        if not cholesky(A, L):
            return False, np.inf, 0.0
        maha, logdet = 0.0, 0.0
        z = np.empty(m)
        for i in range(m):
            t = nu[i]
            for k in range(i):
                t -= L[i, k] * z[k]
            z[i] = t / L[i, i]
            maha += z[i] * z[i]
            logdet += 2.0 * np.log(L[i, i])
        return True, maha, logdet

    @_jit
    def combine2_kernel(xa, xb, Pa, Pb, wa, wb):
        """estimation.imm.imm_combine of two models (weights wa, wb): quaternions sign-aligned to the more
        probable model's (the flipped model's quaternion rows and columns of P with them), weighted mean with
        the quaternion renormalised, P = sum w_j (P_j + D_j D_j^T), symmetrised."""
        n = xa.shape[0]
        d = xa[3] * xb[3] + xa[4] * xb[4] + xa[5] * xb[5] + xa[6] * xb[6]
        sa, sb = 1.0, 1.0
        if d < 0.0:
            if wa >= wb:
                sb = -1.0
            else:
                sa = -1.0
        A = xa.copy()
        B = xb[:n].copy()
        fa = np.ones(n)  # q -> -q flips the quaternion's covariance with every other state: P -> S P S
        fb = np.ones(n)
        for i in range(3, 7):
            A[i] *= sa
            B[i] *= sb
            fa[i] = sa
            fb[i] = sb
        x = np.empty(n)
        for i in range(n):
            x[i] = wa * A[i] + wb * B[i]
        qn = np.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2 + x[6] ** 2)
        for i in range(3, 7):
            x[i] /= qn
        for i in range(n):
            A[i] -= x[i]
            B[i] -= x[i]
        P = np.empty((n, n))
        for i in range(n):
            for j in range(i + 1):
                v = 0.5 * (wa * fa[i] * fa[j] * (Pa[i, j] + Pa[j, i]) + wb * fb[i] * fb[j] * (Pb[i, j] + Pb[j, i]))
                v += wa * A[i] * A[j] + wb * B[i] * B[j]
                P[i, j] = v
                P[j, i] = v
        return x, P

    @_jit
    def forecast_P(x, P, SQ1, c1, Q2, q2s, u0, u1, dt, wm, wc, c, centre, normalize, g):
        L = np.empty_like(P)
        if not cholesky(P, L):
            return x, P, False
        xm, Pm = forecast_kernel(x, L, SQ1, c1, Q2, q2s, u0, u1, dt, wm, wc, c, centre, normalize, g)
        return xm, Pm, True
