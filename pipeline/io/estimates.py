"""An estimate on disk: ``estimates/<variant>.parquet``, one row per filter grid point.

Columns: ``time``, the 16 states (``estimation.model.STATE_NAMES``), with the wind states (robust
profile) ``w_N w_E`` [m/s, NED velocity of the air] and their covariance ``P_wNwN P_wNwE P_wEwE``
[m^2/s^2], the position covariance ``P_nn P_ne P_nd P_ee P_ed P_dd`` [m^2] and, for the IMM variants,
``prob_model1 prob_model2``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from estimation.model import WIND_NAMES, state_names
from pipeline.io.atomic import write_table


def estimate_frame(est) -> pd.DataFrame:
    """A ``pipeline.stages.results.Estimate`` as the file's table."""
    frame = pd.DataFrame(est.x, columns=list(state_names(est.x.shape[1])))
    frame.insert(0, "time", est.time)
    if est.P_wind is not None:
        for i, a in enumerate(WIND_NAMES):
            for j, b in enumerate(WIND_NAMES):
                if j >= i:
                    frame[f"P_{a.replace('_', '')}{b.replace('_', '')}"] = est.P_wind[:, i, j]  # P_wNwN ...
    for i, a in enumerate("ned"):
        for j, b in enumerate("ned"):
            if j >= i:
                frame[f"P_{a}{b}"] = est.P_pos[:, i, j]
    if est.model_prob is not None:
        frame["prob_model1"], frame["prob_model2"] = est.model_prob[:, 0], est.model_prob[:, 1]
    return frame


def write_estimate(folder: str | Path, est) -> Path:
    """``folder/<variant key>.parquet``, atomically."""
    path = Path(folder) / f"{est.variant.key}.parquet"
    write_table(path, estimate_frame(est))
    return path
