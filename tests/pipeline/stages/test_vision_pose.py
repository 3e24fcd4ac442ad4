"""The telemetry pass of guided detection (pipeline.stages.vision.pose_prior): where the GPS is
trusted the true position lies inside the predicted 99.9 % region; the race's unreliable-GPS window
(the simulator's jammed/biased GPS between G5 and G8 of lap 1) is not trusted (candidates there are
judged by geometry only), and the covariance still holds the truth there: the pylon regions grow with
it (the IMM's GPS offset states) instead of becoming the whole frame.  On 22 s of the seed-1 race
around that window (a short log: fast)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import yaml

from pipeline.io.race_folder import load_race
from pipeline.io.telemetry import load_telemetry
from pipeline.stages.vision import pose_prior
from tests.support.vision_race import race  # noqa: F401  (session fixture)

SPAN = (14.0, 36.0)  # [s] around lap 1's unreliable window (21.9-31.6 s)


def test_pose_prior_is_honest_where_trusted_and_distrusts_the_unreliable_window(race):  # noqa: F811
    r = load_race(race)
    tel = load_telemetry(r.telemetry_path, r.track).between(*SPAN)
    pose, note = pose_prior(tel)
    assert note is None and pose is not None
    truth = pd.read_parquet(race / "truth.parquet")
    truth = truth[(truth.time >= pose.time[0]) & (truth.time <= pose.time[-1])]
    t = truth.time.to_numpy()
    k = np.clip(np.searchsorted(pose.time, t), 0, len(pose.time) - 1)
    err = pose.position[k, :2] - truth[["x_E", "y_E"]].to_numpy()
    m2 = np.einsum("ki,kij,kj->k", err, np.linalg.inv(pose.cov[k, :2, :2]), err)
    trusted = pose.trusted[k]
    window = yaml.safe_load((race / "meta.yaml").read_text())["unreliable_gps"][0]
    inside = (t > window["start"]) & (t < window["end"])
    assert not trusted[inside].any()  # GPS unreliable: the horizontal position is not used
    assert trusted[t < window["start"] - 4.0].mean() > 0.9  # good GPS before it: trusted
    assert trusted.any() and np.mean(m2[trusted] < 13.8) >= 0.999  # chi2(2) 99.9 %: the region holds the truth
    # jammed: tens of metres off, and the covariance says so (the regions are drawn from it there too)
    assert np.abs(err[inside]).max() > 10.0 and np.mean(m2[~trusted] < 13.8) >= 0.999
    assert np.all(np.isfinite(pose.cov)) and np.all(pose.heading_sigma > 0)


def test_the_pose_priors_height_sigma_holds_the_baros_slow_error(race):  # noqa: F811
    """The altitude follows the baro, whose offset and drift (specs: 2 m, 0.01 m/s) no state carries.  Without
    them the prior's height sigma was 0.65-0.9 m with the height 2-3 m off (the simulated baro offset), and the
    guided detector's water-plane test refused the demo's G9 pylons: 16 of 18 passages."""
    r = load_race(race)
    tel = load_telemetry(r.telemetry_path, r.track).between(*SPAN)
    pose, _ = pose_prior(tel)
    truth = pd.read_parquet(race / "truth.parquet")
    z = np.interp(pose.time, truth.time.to_numpy(), truth.z_E.to_numpy())
    m2 = (pose.position[:, 2] - z) ** 2 / pose.cov[:, 2, 2]
    assert np.mean(m2 < 10.83) >= 0.999  # chi2(1) 99.9 %


def test_the_covariance_does_not_shrink_within_a_distrusted_run():
    from pipeline.stages.vision import no_shrink_while_distrusted

    sig = np.array([3.0, 3.0, 20.0, 50.0, 8.0, 60.0, 3.0, 2.0])  # [m] horizontal sigma of each sample
    trusted = np.array([True, False, False, False, False, False, True, False])
    cov = np.stack([np.diag([s**2, (0.5 * s) ** 2, 4.0]) for s in sig])
    out = no_shrink_while_distrusted(cov, trusted)
    major = np.sqrt(np.linalg.eigvalsh(out[:, :2, :2])[:, -1])
    # the IMM's 8 m after 50 m (no trustworthy fix in between) is held at 50 m; trusted samples and a new
    # distrusted run start from their own covariance
    assert np.allclose(major, [3.0, 3.0, 20.0, 50.0, 50.0, 60.0, 3.0, 2.0])
    assert np.array_equal(out[:, 2, 2], cov[:, 2, 2]) and np.array_equal(out[:4], cov[:4])
