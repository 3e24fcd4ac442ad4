"""Every row's measurement vector of a grid packed into flat arrays, once, before the time loop.

What a row's :class:`estimation.measurements.MeasurementVector` holds that does not depend on the state
(the samples present and valid, their values, R blocks, declared models, bearing parameters and gate
thresholds) is laid out per sample in the grid's row order, so that the compiled pass
(:mod:`estimation.fastpass_kernels`) reads a row's vector without a Python object per row.  Sample ``k`` of
row ``r`` (``row_start[r] <= k < row_start[r + 1]``, in the grid's sample order, ``TimeGrid.item_row``, the
invalid ones left out: exactly :meth:`estimation.grid.TimeGrid.measurement`'s samples) has:

``stream[k]``, ``index[k]`` (sample in its stream), ``dim[k]``, ``flat[k]`` (its first value in ``y``,
``sel``, ``sgn``), ``code[k]`` (-1 linear, else :data:`estimation.fastukf.COMPILED`, ``UNCOMPILED``: stepped
in Python), ``quat[k]``, ``thr[k]`` (the gate's chi-square threshold of its dof,
:func:`estimation.gating.gate_threshold`; -1: not gated: no gate, or an exempt stream),
``R[roff[k]:roff[k] + dim[k]**2]`` (its R block, row-major), ``params[pidx[k]]`` (the bearing's 27
parameters; pidx -1 for other streams).  ``python_row[r]``: the row holds a sample of the adaptive stream
(GPS: AUKF-CS window, sequential test, IMM mixing run in Python, at 5 Hz) or an uncompiled model.  ``R_gate`` (laid out
as ``R``): the R the gate judges each sample by (MeasurementStream.R_gate; R where a stream has none).
``skipped[name]``: the stream's non-finite samples inside the grid (each pass visits every row once).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation import bearing
from estimation.fastukf import plan
from estimation.gating import gate_threshold

UNCOMPILED = -2  # code of a model without a kernel (numpy backend only)


@dataclass(frozen=True)
class RowPack:
    row_start: np.ndarray
    stream: np.ndarray
    index: np.ndarray
    row: np.ndarray
    dim: np.ndarray
    flat: np.ndarray
    code: np.ndarray
    quat: np.ndarray
    thr: np.ndarray
    R: np.ndarray
    roff: np.ndarray
    params: np.ndarray
    pidx: np.ndarray
    y: np.ndarray
    sel: np.ndarray
    sgn: np.ndarray
    R_gate: np.ndarray
    python_row: np.ndarray
    skipped: dict


def build_row_pack(g, streams, adaptive_name: str, gate_sigma, exempt) -> RowPack:
    """The :class:`RowPack` of grid ``g`` (module docstring); ValueError naming a stream the kernels cannot run."""
    K = g.time.shape[0]
    info = []
    for s in streams:
        try:  # the declared model: rows' selected states and signs, or its kernel
            p = plan((s.h,), (s.name,))
            sel, sgn, code = p.sel, p.sgn, (-1 if p.codes.size == 0 else int(p.codes[0]))
        except ValueError:  # not compiled (numpy backend): its rows are stepped in Python
            sel, sgn, code = np.full(s.dim, -1), np.ones(s.dim), UNCOMPILED
        dof = s.dim - (1 if s.quaternion else 0)
        thr = -1.0 if gate_sigma is None or s.name in exempt else gate_threshold(gate_sigma, dof)
        info.append((sel, sgn, code, thr))
    good = np.zeros(g.item_row.shape[0], dtype=bool)
    for s_idx, v in enumerate(g.valid):
        k = np.flatnonzero(g.item_stream == s_idx)
        good[k] = np.asarray(v, dtype=bool)[g.item_index[k]]
    skipped = {s.name: int(np.count_nonzero(~good[g.item_stream == i])) for i, s in enumerate(streams)}
    row, stream, index = g.item_row[good], g.item_stream[good], g.item_index[good]
    NS = row.shape[0]
    dims = np.array([s.dim for s in streams], dtype=np.int64)
    dim = dims[stream] if NS else np.zeros(0, dtype=np.int64)
    flat = np.concatenate([[0], np.cumsum(dim)]).astype(np.int64)
    NY = int(flat[-1])
    y = np.empty(NY)
    sel = np.empty(NY, dtype=np.int64)
    sgn = np.empty(NY)
    roff = np.concatenate([[0], np.cumsum(dim * dim)]).astype(np.int64)
    R = np.empty(int(roff[-1]))
    R_gate = np.empty(int(roff[-1]))
    has_params = np.array([s.params is not None for s in streams], dtype=bool)
    with_p = has_params[stream] if NS else np.zeros(0, dtype=bool)
    pidx = np.where(with_p, np.cumsum(with_p) - 1, -1).astype(np.int64)
    params = np.zeros((int(with_p.sum()), bearing.N_PARAMS))
    code = np.empty(NS, dtype=np.int64)
    quat = np.zeros(NS, dtype=np.bool_)
    thr = np.empty(NS)
    for s_idx, s in enumerate(streams):  # vectorised per stream
        k = np.flatnonzero(stream == s_idx)
        if k.size == 0:
            continue
        d = s.dim
        cols = flat[k][:, None] + np.arange(d)
        y[cols] = s.values[index[k]]
        sel[cols] = info[s_idx][0]
        sgn[cols] = info[s_idx][1]
        R[roff[k][:, None] + np.arange(d * d)] = s.R[index[k]].reshape(-1, d * d)
        R_g = s.R if s.R_gate is None else s.R_gate
        R_gate[roff[k][:, None] + np.arange(d * d)] = R_g[index[k]].reshape(-1, d * d)
        if s.params is not None:
            params[pidx[k]] = s.params[index[k]]
        code[k], quat[k], thr[k] = info[s_idx][2], bool(s.quaternion), info[s_idx][3]
    row_start = np.searchsorted(row, np.arange(K + 1)).astype(np.int64)
    python_row = np.zeros(K, dtype=np.bool_)
    adaptive = [i for i, s in enumerate(streams) if s.name == adaptive_name]
    if adaptive:
        python_row[row[np.isin(stream, adaptive)]] = True
    python_row[row[code == UNCOMPILED]] = True
    return RowPack(row_start, stream, index, row, dim, flat[:-1].copy(), code, quat, thr, R, roff[:-1].copy(),
                   params, pidx, y, sel, sgn, R_gate, python_row, skipped)
