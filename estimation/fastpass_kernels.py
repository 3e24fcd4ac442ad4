"""The time loop compiled: runs of grid rows stepped inside one numba call (UKF / AUKF-CS, and the IMM's two
models together), for :mod:`estimation.filter_pass`.

Each kernel steps rows ``r, r + d, ...`` (d = +1 forward, -1 backward) from the state it is given: forecast
eq. (10) (the same kernel as :mod:`estimation.fastukf`), the row's measurement vector read from the
:class:`estimation.row_pack.RowPack`, measurement forecast eq. (10), the innovation gate per sample
(:mod:`estimation.gating`: d^2 against the sample's chi-square threshold), data assimilation eq. (11) with
the samples that passed, the innovation records, the per-row outputs and the chunk the sink receives.  It
returns ``(status, r, ci, state...)``: status 0 = the chunk is full or the pass is done; 1 = row ``r`` must
be stepped in Python (a row of the adaptive stream, a matrix that is not positive definite where the numpy
fallbacks take over, or a non-finite state), the state returned being the one *before* row ``r``'s forecast.
Same operations in the same order as the per-step kernels, so both backends stay equal to round-off.
"""

from __future__ import annotations

import numpy as np

from estimation.fastukf_kernels import AVAILABLE

if AVAILABLE:
    import numba

    from estimation.fastukf_kernels import (
        assimilate_kernel,
        cholesky,
        combine2_kernel,
        forecast_kernel,
        measure_kernel,
        quadratic_logdet_kernel,
    )
    from estimation.velocity_error import propagate_inplace as velocity_error_propagate

    _jit = numba.njit(cache=True, fastmath=True, nogil=True, error_model="numpy")
    # Copies of the array-returning kernels that Python also calls, for calls from these kernels only: a cached
    # specialisation first compiled inside another kernel cannot box its arrays when a later process calls it
    # from Python with the same signature (numba: "NRT_adapt_ndarray_to_python: 'descr' is NULL").  Not cached
    # themselves: their code is compiled into the cached kernels below.
    _inner = numba.njit(fastmath=True, nogil=True, error_model="numpy")
    assimilate_kernel = _inner(assimilate_kernel.py_func)
    combine2_kernel = _inner(combine2_kernel.py_func)
    measure_kernel = _inner(measure_kernel.py_func)
    _LOG_2PI = float(np.log(2.0 * np.pi))

    @_jit
    def row_vector(r, row_start, dim, flat, code, quat, thr, Rs, roff, params_s, pidx, y_flat, sel_flat, sgn_flat):
        """The stacked vector of row r: y, block-diagonal R, per row selected state and sign, the nonlinear
        codes in order, the first rows of the quaternion blocks, the bearing parameters in order, the first
        row of each sample (estimation.measurements.stack_measurements, fastukf.plan)."""
        a, b = row_start[r], row_start[r + 1]
        m, nc, nq, nb = 0, 0, 0, 0
        for k in range(a, b):
            m += dim[k]
            if code[k] >= 0:
                nc += 1
            if code[k] == 1:
                nb += 1
            if quat[k]:
                nq += 1
        y = np.empty(m)
        R = np.zeros((m, m))
        sel = np.empty(m, dtype=np.int64)
        sgn = np.empty(m)
        codes = np.empty(nc, dtype=np.int64)
        qs = np.empty(nq, dtype=np.int64)
        prm = np.empty((nb, params_s.shape[1]))
        off = np.empty(b - a, dtype=np.int64)
        o, ic, iq, ib = 0, 0, 0, 0
        for k in range(a, b):
            d = dim[k]
            off[k - a] = o
            for i in range(d):
                y[o + i] = y_flat[flat[k] + i]
                sel[o + i] = sel_flat[flat[k] + i]
                sgn[o + i] = sgn_flat[flat[k] + i]
                for j in range(d):
                    R[o + i, o + j] = Rs[roff[k] + i * d + j]
            if code[k] >= 0:
                codes[ic] = code[k]
                ic += 1
            if code[k] == 1:
                prm[ib, :] = params_s[pidx[k]]
                ib += 1
            if quat[k]:
                qs[iq] = o
                iq += 1
            o += d
        return y, R, sel, sgn, codes, qs, prm, off

    @_jit
    def align(y, ref, qs):
        """Copy of y with each quaternion block (first rows qs) flipped to ref's hemisphere (attitude.align_blocks)."""
        yy = y.copy()
        for o in qs:
            if yy[o] * ref[o] + yy[o + 1] * ref[o + 1] + yy[o + 2] * ref[o + 2] + yy[o + 3] * ref[o + 3] < 0.0:
                for i in range(4):
                    yy[o + i] = -yy[o + i]
        return yy

    @_jit
    def measure(x, P, sel, sgn, codes, m, wm, wc, c, centre, prm):
        """(ok, y_hat, P_yy without R, P_xy): fastukf.FastUKF.measure (ok False: P has no Cholesky factor where
        the nonlinear rows need one: the numpy fallback's clipped square root)."""
        n = x.shape[0]
        S = np.empty((n, n)) if codes.shape[0] > 0 else np.empty((0, 0))
        if codes.shape[0] > 0 and not cholesky(P, S):
            return False, np.empty(0), np.empty((0, 0)), np.empty((0, 0))
        y_hat, P_yy, P_xy = measure_kernel(x, P, S, sel, sgn, codes, m, wm, wc, c, centre, prm)
        return True, y_hat, P_yy, P_xy

    @_jit
    def gate(nu, P_yy, a, b, dim, off, thr, keep, Rs, Rgs, roff):
        """estimation.gating.accepted_samples: keep[k] = d^2 of sample k <= its threshold (thr < 0: not gated),
        against P_yy with the sample's gate R (``Rgs``, the pack's R_gate; = R for most streams) in place of its R
        (estimation.engines._gated)."""
        for k in range(a, b):
            if thr[k] < 0.0:
                keep[k - a] = True
                continue
            o, d = off[k - a], dim[k]
            S = P_yy[o:o + d, o:o + d].copy()
            for i in range(d):
                for j in range(d):
                    S[i, j] = S[i, j] + (Rgs[roff[k] + i * d + j] - Rs[roff[k] + i * d + j])
            ok, maha, _ = quadratic_logdet_kernel(nu[o:o + d].copy(), S)
            keep[k - a] = ok and maha <= thr[k]

    @_jit
    def kept_rows(a, b, dim, off, keep):
        """estimation.gating.rows_of: the rows of the kept samples, ascending."""
        nr = 0
        for k in range(a, b):
            if keep[k - a]:
                nr += dim[k]
        rows = np.empty(nr, dtype=np.int64)
        i = 0
        for k in range(a, b):
            if keep[k - a]:
                for j in range(dim[k]):
                    rows[i] = off[k - a] + j
                    i += 1
        return rows

    @_jit
    def assimilate_kept(x, P, y, y_hat, P_yy, P_xy, rows, normalize):
        """(ok, x, P): eq. (11) with the rows of the kept samples (engines._assimilate_kept with
        fastukf.data_assimilation; ok False: that P_yy has no Cholesky factor, the numpy fallback's case)."""
        nr = rows.shape[0]
        if nr == 0:
            return True, x, P
        n = x.shape[0]
        Pyy = np.empty((nr, nr))
        Pxy = np.empty((n, nr))
        nu = np.empty(nr)
        for i in range(nr):
            nu[i] = y[rows[i]] - y_hat[rows[i]]  # eq. (12)
            for j in range(nr):
                Pyy[i, j] = P_yy[rows[i], rows[j]]
            for j in range(n):
                Pxy[j, i] = P_xy[j, rows[i]]
        L = np.empty((nr, nr))
        if not cholesky(Pyy, L):
            return False, x, P
        xn, Pn = assimilate_kernel(x, P, nu, Pyy, Pxy, L, normalize)
        return True, xn, Pn

    @_jit
    def forecast_step(x, P, prev, r, time, u_grid, T_in, q2_period, gm, SQ1, Q2, wm, wc, c, centre, normalize, g):
        """(ok, x, P) of the step prev -> r (estimation.grid.TimeGrid.step, fastukf.FastUKF.forecast), then the
        velocity error's linear step when ``gm`` = [tau, sigma^2] is not empty (engines: estimation.velocity_error;
        numba's cache tracks this file only: after editing velocity_error.py delete estimation/__pycache__/*.nbi,
        *.nbc)."""
        dt = time[r] - time[prev]
        a = min(r, prev)
        c1 = np.sqrt(T_in[a] / abs(dt))
        L = np.empty_like(P)
        if not cholesky(P, L):
            return False, x, P
        xm, Pm = forecast_kernel(x, L, SQ1, c1, Q2, abs(dt) / q2_period, u_grid[prev], u_grid[r], dt, wm, wc, c,
                                 centre, normalize, g)
        if gm.shape[0] > 0:
            velocity_error_propagate(xm, Pm, dt, gm[0], gm[1])
        return _finite(xm, Pm), xm, Pm  # non-finite: to the Python row, which names it

    _EXP = np.int64(0x7FF0000000000000)  # IEEE 754 double: all exponent bits set = inf or NaN

    @_jit
    def _nonfinite_bits(a):
        """Any inf or NaN in ``a``, from the bits: fastmath lets the compiler assume np.isfinite is always True."""
        b = np.ascontiguousarray(a).reshape(-1).view(np.int64)
        for i in range(b.shape[0]):
            if b[i] & _EXP == _EXP:
                return True
        return False

    @_jit
    def _finite(x, P):
        return not (_nonfinite_bits(x) or _nonfinite_bits(P))

    @_jit
    def _record(a, b, dim, flat, roff, off, nu, S, R, keep, rec_nu, rec_S, rec_R, rec_acc):
        for k in range(a, b):
            o, d = off[k - a], dim[k]
            rec_acc[k] = keep[k - a]
            for i in range(d):
                rec_nu[flat[k] + i] = nu[o + i]
                for j in range(d):
                    rec_S[roff[k] + i * d + j] = S[o + i, o + j]
                    rec_R[roff[k] + i * d + j] = R[o + i, o + j]

    @_jit
    def _outputs(r, x, P, X_out, Ppos_out, Pdiag_out):
        n = x.shape[0]
        for i in range(n):
            X_out[r, i] = x[i]
            Pdiag_out[r, i] = P[i, i]
        for i in range(3):
            for j in range(3):
                Ppos_out[r, i, j] = P[7 + i, 7 + j]

    @_jit
    def single_rows(r, r_end, d, has_prev, x, P,
                    time, u_grid, T_in, q2_period, gm, SQ1, Q2, wfm, wfc, cf, centre_f, wmm, wmc, cm, centre_m,
                    normalize, grav,
                    row_start, dim, flat, code, quat, thr, Rs, roff, params_s, pidx, y_flat, sel_flat, sgn_flat,
                    Rgs, python_row,
                    X_out, Ppos_out, Pdiag_out, at_meas, want_pred, cxp, cPp, cx, cP, ci,
                    rec_nu, rec_S, rec_R, rec_acc):
        """Filter 1 (and Filter 2 between adaptive-stream epochs) over rows r, r + d, ... (module docstring)."""
        C = cx.shape[0]
        while r != r_end and ci < C:
            if python_row[r]:
                return 1, r, ci, x, P
            xf, Pf = x, P
            if has_prev:
                ok, xf, Pf = forecast_step(x, P, r - d, r, time, u_grid, T_in, q2_period, gm, SQ1, Q2, wfm, wfc, cf,
                                           centre_f, normalize, grav)  # eq. (10); backward: dt < 0, eq. (15)
                if not ok:
                    return 1, r, ci, x, P
            if want_pred:
                cxp[ci] = xf
                cPp[ci] = Pf
            a, b = row_start[r], row_start[r + 1]
            if b > a:
                y0, R, sel, sgn, codes, qs, prm, off = row_vector(r, row_start, dim, flat, code, quat, thr, Rs, roff,
                                                                  params_s, pidx, y_flat, sel_flat, sgn_flat)
                m = y0.shape[0]
                ok, y_hat, P_yy, P_xy = measure(xf, Pf, sel, sgn, codes, m, wmm, wmc, cm, centre_m, prm)
                if not ok:
                    return 1, r, ci, x, P
                y = align(y0, y_hat, qs)
                P_yy += R
                nu = y - y_hat  # eq. (12)
                keep = np.empty(b - a, dtype=np.bool_)
                gate(nu, P_yy, a, b, dim, off, thr, keep, Rs, Rgs, roff)
                ok, xf, Pf = assimilate_kept(xf, Pf, y, y_hat, P_yy, P_xy, kept_rows(a, b, dim, off, keep),
                                             normalize)  # eq. (11); backward: y_{-k}, eq. (16)
                if not ok or not _finite(xf, Pf):
                    return 1, r, ci, x, P
                _record(a, b, dim, flat, roff, off, nu, P_yy, R, keep, rec_nu, rec_S, rec_R, rec_acc)
                at_meas[r] = True
            _outputs(r, xf, Pf, X_out, Ppos_out, Pdiag_out)
            cx[ci] = xf
            cP[ci] = Pf
            ci += 1
            x, P = xf, Pf
            has_prev = True
            r += d
        return 0, r, ci, x, P

    @_jit
    def offset_propagate(x, P, dt, tau, var):
        """estimation.gps_offset.propagate on the offset states (the last two), in place."""
        phi = np.exp(-abs(dt) / tau)
        n = x.shape[0]
        for i in range(n - 2, n):
            x[i] *= phi
            for j in range(n):
                P[i, j] *= phi
        for i in range(n):
            for j in range(n - 2, n):
                P[i, j] *= phi
        for i in range(n - 2, n):
            P[i, i] += var * (1.0 - phi * phi)

    @_jit
    def _log_lik(y, y_hat, P_yy, rows):
        """(ok, log N(nu; 0, S)) on the rows (linalg.gaussian_log_likelihood; ok False: S not positive definite)."""
        nr = rows.shape[0]
        nu = np.empty(nr)
        S = np.empty((nr, nr))
        for i in range(nr):
            nu[i] = y[rows[i]] - y_hat[rows[i]]
            for j in range(nr):
                S[i, j] = P_yy[rows[i], rows[j]]
        ok, maha, logdet = quadratic_logdet_kernel(nu, S)
        return ok, -0.5 * maha - 0.5 * logdet - 0.5 * nr * _LOG_2PI

    @_jit
    def imm_rows(r, r_end, d, has_prev, x1, P1, x2, P2, c, mu, log_lik, has_ll, evidence_all,
                 has_offset, tau, var,
                 time, u_grid, T_in, q2_period, gm, SQ1, Q2a, Q2b, wfm_a, wfc_a, cf_a, wfm_b, wfc_b, cf_b, centre_f,
                 wmm_a, wmc_a, cm_a, wmm_b, wmc_b, cm_b, centre_m, normalize, grav,
                 row_start, dim, flat, code, quat, thr, Rs, roff, params_s, pidx, y_flat, sel_flat, sgn_flat,
                 Rgs, python_row,
                 X_out, Ppos_out, Pdiag_out, at_meas, c_out, mu_out, want_pred, cxp, cPp, cx, cP, ci,
                 rec_nu, rec_S, rec_R, rec_acc):
        """Filter 3 between adaptive-stream epochs: both model-matched UKFs step each row in this one call
        (engines._IMMEngine.forecast / assimilate without the adaptive block), the model evidence of every
        accepted sample summed into log_lik (``evidence_all``), the combined estimate (Bar-Shalom step 5) and
        the mixture innovation recorded.  Returns (status, r, ci, x1, P1, x2, P2, log_lik, has_ll)."""
        C = cx.shape[0]
        n = x1.shape[0]
        w0, w1 = c[0], c[1]
        while r != r_end and ci < C:
            if python_row[r]:
                return 1, r, ci, x1, P1, x2, P2, log_lik, has_ll
            a1, B1, a2, B2 = x1, P1, x2, P2
            if has_prev:
                ok, a1, B1 = forecast_step(x1, P1, r - d, r, time, u_grid, T_in, q2_period, gm, SQ1, Q2a, wfm_a, wfc_a,
                                           cf_a, centre_f, normalize, grav)  # eq. (10), model 1
                if not ok:
                    return 1, r, ci, x1, P1, x2, P2, log_lik, has_ll
                ok, a2, B2 = forecast_step(x2, P2, r - d, r, time, u_grid, T_in, q2_period, gm, SQ1, Q2b, wfm_b, wfc_b,
                                           cf_b, centre_f, normalize, grav)  # eq. (10), model 2
                if not ok:
                    return 1, r, ci, x1, P1, x2, P2, log_lik, has_ll
                if has_offset:
                    offset_propagate(a2, B2, time[r] - time[r - d], tau, var)
            xc, Pc = combine2_kernel(a1, a2[:n], B1, B2[:n, :n], w0, w1)
            if want_pred:
                cxp[ci] = xc
                cPp[ci] = Pc
            a, b = row_start[r], row_start[r + 1]
            ll = log_lik.copy()
            hl = has_ll
            if b > a:
                y0, R, sel, sgn, codes, qs, prm, off = row_vector(r, row_start, dim, flat, code, quat, thr, Rs, roff,
                                                                  params_s, pidx, y_flat, sel_flat, sgn_flat)
                m = y0.shape[0]
                ok1, yh1, Pyy1, Pxy1 = measure(a1, B1, sel, sgn, codes, m, wmm_a, wmc_a, cm_a, centre_m, prm)
                ok2, yh2, Pyy2, Pxy2 = measure(a2, B2, sel, sgn, codes, m, wmm_b, wmc_b, cm_b, centre_m, prm)
                if not (ok1 and ok2):
                    return 1, r, ci, x1, P1, x2, P2, log_lik, has_ll
                y1 = align(y0, yh1, qs)
                y2 = align(y0, yh2, qs)
                Pyy1 += R
                Pyy2 += R
                k1 = np.empty(b - a, dtype=np.bool_)
                k2 = np.empty(b - a, dtype=np.bool_)
                gate(y1 - yh1, Pyy1, a, b, dim, off, thr, k1, Rs, Rgs, roff)
                gate(y2 - yh2, Pyy2, a, b, dim, off, thr, k2, Rs, Rgs, roff)
                keep = k1 | k2  # a sample every model rejects is an outlier: no evidence either way
                if evidence_all:  # Bar-Shalom step 3, engines._IMMEngine._add_evidence
                    rows = kept_rows(a, b, dim, off, keep)
                    if rows.shape[0] > 0:
                        okl1, l1 = _log_lik(y1, yh1, Pyy1, rows)
                        okl2, l2 = _log_lik(y2, yh2, Pyy2, rows)
                        if not (okl1 and okl2):
                            return 1, r, ci, x1, P1, x2, P2, log_lik, has_ll
                        if hl:
                            ll[0] += l1
                            ll[1] += l2
                        else:
                            ll[0], ll[1] = l1, l2
                            hl = True
                ok1, a1, B1 = assimilate_kept(a1, B1, y1, yh1, Pyy1, Pxy1, kept_rows(a, b, dim, off, k1), normalize)
                ok2, a2, B2 = assimilate_kept(a2, B2, y2, yh2, Pyy2, Pxy2, kept_rows(a, b, dim, off, k2), normalize)
                if not (ok1 and ok2 and _finite(a1, B1) and _finite(a2, B2)):
                    return 1, r, ci, x1, P1, x2, P2, log_lik, has_ll
                # the IMM's combined innovation: moments of the two-component mixture of predictions
                yr = align(y0, yh1 if w0 >= w1 else yh2, qs)
                yh1 = align(yh1, yr, qs)
                yh2 = align(yh2, yr, qs)
                nu = np.empty(m)
                S = np.empty((m, m))
                Rc = np.empty((m, m))
                for i in range(m):
                    nu[i] = yr[i] - (w0 * yh1[i] + w1 * yh2[i])
                    di = yh1[i] - yh2[i]
                    for j in range(m):
                        S[i, j] = w0 * Pyy1[i, j] + w1 * Pyy2[i, j] + (w0 * w1) * (di * (yh1[j] - yh2[j]))
                        Rc[i, j] = w0 * R[i, j] + w1 * R[i, j]
                xc, Pc = combine2_kernel(a1, a2[:n], B1, B2[:n, :n], w0, w1)
                if not _finite(xc, Pc):
                    return 1, r, ci, x1, P1, x2, P2, log_lik, has_ll
                _record(a, b, dim, flat, roff, off, nu, S, Rc, keep, rec_nu, rec_S, rec_R, rec_acc)
                at_meas[r] = True
            _outputs(r, xc, Pc, X_out, Ppos_out, Pdiag_out)
            c_out[r] = c
            mu_out[r] = mu
            cx[ci] = xc
            cP[ci] = Pc
            ci += 1
            x1, P1, x2, P2 = a1, B1, a2, B2
            log_lik, has_ll = ll, hl
            has_prev = True
            r += d
        return 0, r, ci, x1, P1, x2, P2, log_lik, has_ll
