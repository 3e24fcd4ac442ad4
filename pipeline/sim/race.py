"""Synthetic race with ground truth: trajectory, attitude, sensors, passages, race folder.

``simulate_race(track, scenario, seed, laps=None) -> SimulatedRace`` builds
everything in memory; ``write_race(race, out_dir)`` writes the race folder of
docs/architecture.md ("Simulated race folder"); ``pipeline.race.load_race``
reads it back.  Same seed, same output.

Time: t = 0 at the start of the recording, ``trajectory.lead_in`` seconds of
straight flight before the first gate.  IMU stamps k / imu.rate; AHRS, baro and
pitot on every (imu.rate / rate)-th IMU stamp; GPS stamps offset by
``gps.time_offset`` from the IMU grid (their own telemetry rows when the offset
is not a multiple of the IMU period).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from estimation import model
from estimation.constants import GRAVITY as G0
from pipeline.errors import RacepathError
from pipeline.io.track import MAX_LAPS, Track
from pipeline.sim import sensors as sim_sensors
from pipeline.sim.faults import apply_faults
from pipeline.sim.flight import FlightModel, Wind
from pipeline.sim.scenario import Scenario
from pipeline.sim.trajectory import Trajectory, build_trajectory

TELEMETRY_COLUMNS = (
    "time", "ax", "ay", "az", "p", "q", "r", "roll", "pitch", "yaw",
    "baro_alt", "tas", "gps_lat", "gps_lon", "gps_alt",
)
TRUTH_EXTRA = ("p", "q", "r", "wind_n", "wind_e", "wind_d", "A_x", "A_y", "A_z", "tas", "alpha", "beta", "load")
SEARCH = 1.0  # s either side of the design passage time searched for the crossing
# Largest lift load factor of a simulated path [g]: the ultimate load of a race airframe, its +10 g limit
# load (Edge 540 / MXS-R class) times the certification safety factor 1.5 (14 CFR 23.303).  The designed
# turns pull at most 10 g (scenario turn_load, pull_load); a path beyond 15 g is not flyable at all.
MAX_LOAD = 15.0


@dataclass
class SimulatedRace:
    """A simulated race in memory (tables in the race-folder contract)."""

    track: Track
    scenario: Scenario
    seed: int
    laps: int
    telemetry: pd.DataFrame
    truth: pd.DataFrame  # at the IMU stamps
    truth_highrate: pd.DataFrame
    passages: pd.DataFrame
    unreliable_gps: list[dict]  # resolved unreliable GPS windows, {start, end, ...}
    gps: pd.DataFrame  # GPS stamps: time, true and measured NED, bias, flags
    meta: dict = field(default_factory=dict)
    trajectory: Trajectory | None = None
    flight: FlightModel | None = None


def _truth_table(ev: dict, bias: np.ndarray) -> pd.DataFrame:
    x = np.zeros((len(ev["time"]), model.N_STATE))
    x[:, model.VEL] = ev["uvw"]
    x[:, model.QUAT] = ev["quaternion"]
    x[:, model.POS] = ev["position"]
    x[:, 10:16] = bias
    cols = {"time": ev["time"]}
    cols.update({name: x[:, i] for i, name in enumerate(model.STATE_NAMES)})
    cols.update({"p": ev["omega"][:, 0], "q": ev["omega"][:, 1], "r": ev["omega"][:, 2]})
    cols.update({"wind_n": ev["wind"][:, 0], "wind_e": ev["wind"][:, 1], "wind_d": ev["wind"][:, 2]})
    f = ev["specific_force"]
    cols.update({"A_x": f[:, 0], "A_y": f[:, 1], "A_z": f[:, 2]})
    cols.update({"tas": ev["tas"], "alpha": ev["alpha"], "beta": ev["beta"], "load": ev["load"]})
    return pd.DataFrame(cols)


def find_passages(track: Track, trajectory: Trajectory) -> pd.DataFrame:
    """True CG crossing of each gate's vertical plane, by root finding on the position spline.

    Raises RacepathError if the path crosses a gate line outside its pylons or
    above them: the simulated race would not be a valid race.
    """
    rows = []
    for lap, gid, t_design, _down in trajectory.passage_guess:
        gate = track.gate(gid)
        normal = track.normal(gid)
        centre = gate.centre[:2]

        def signed(t, normal=normal, centre=centre):
            return float((trajectory.position(t)[:2] - centre) @ normal)

        lo, hi = max(t_design - SEARCH, trajectory.t_start), min(t_design + SEARCH, trajectory.t_end)
        if signed(lo) >= 0.0 or signed(hi) <= 0.0:
            raise RacepathError(f"simulated path does not cross gate {gid} of lap {lap} near t = {t_design:.2f} s")
        t_cross = brentq(signed, lo, hi, xtol=1e-10, rtol=1e-14)
        pos = trajectory.position(t_cross)
        along_line = gate.line[1] - gate.line[0]
        lateral = float((pos[:2] - centre) @ along_line / np.linalg.norm(along_line))
        if abs(lateral) >= 0.5 * gate.width or not 0.0 < -pos[2] < gate.height:
            raise RacepathError(
                f"simulated path misses gate {gid} of lap {lap}: {lateral:+.1f} m from the centre, "
                f"{-pos[2]:.1f} m high (gate {gate.width:.1f} m wide, {gate.height:.1f} m high)"
            )
        rows.append((lap, gid, t_cross, pos[0], pos[1], pos[2], lateral, -pos[2]))
    return pd.DataFrame(rows, columns=["lap", "gate_id", "time", "north", "east", "down", "lateral", "altitude"])


def _check_flyable(load: np.ndarray, t: np.ndarray, passages: pd.DataFrame) -> None:
    """Refuse a path no airframe flies: lift beyond MAX_LOAD (a track whose gates leave no room to turn
    between them without a ``maneuver_after``, e.g. two gates flown back and forth)."""
    k = int(np.argmax(load))
    if load[k] <= MAX_LOAD:
        return
    before = passages[passages["time"] <= t[k]]
    after = f" after gate {before['gate_id'].iloc[-1]} of lap {int(before['lap'].iloc[-1])}" if len(before) else ""
    raise RacepathError(
        f"simulated path pulls {load[k]:.0f} g at t = {t[k]:.2f} s{after}, beyond the {MAX_LOAD:g} g no race "
        "airframe survives: the track leaves no room to turn there (give the gate a maneuver_after, e.g. "
        "high_g_turn, or space the gates)"
    )


def _gate_of(track: Track, ref: str, key: str) -> str:
    """A gate id, or ``#k``: the k-th gate (from 1) of the track's order."""
    if ref.startswith("#"):
        k = ref[1:]
        if not k.isdigit() or not 1 <= int(k) <= len(track.order):
            raise RacepathError(
                f"scenario: key '{key}': '{ref}' is not a gate position (#1 to #{len(track.order)}, track {track.name})"
            )
        return track.order[int(k) - 1]
    if ref not in track.gates:
        raise RacepathError(f"scenario: key '{key}': unknown gate '{ref}' (track {track.name})")
    return ref


def _position_fits(track: Track, ref: str) -> bool:
    return not ref.startswith("#") or (ref[1:].isdigit() and 1 <= int(ref[1:]) <= len(track.order))


def resolve_windows(scenario: Scenario, track: Track, passages: pd.DataFrame, t_end: float) -> list[dict]:
    """Unreliable-GPS windows in seconds; gate windows from the passage times.

    ``{from_gate, to_gate, lap}``: from the passage of from_gate in that lap to the
    next passage of to_gate after it (the next lap's when to_gate comes earlier in
    the lap order; the end of the recording when that lap is not flown).  Windows
    of laps that are not flown are dropped; time windows are clipped to the recording.
    """
    times = {(int(r.lap), r.gate_id): float(r.time) for r in passages.itertuples()}
    out = []
    for i, w in enumerate(scenario.gps.windows):
        key = f"gps.windows[{i}]"
        if w.start is not None:
            start, end = max(w.start, 0.0), min(w.end, t_end)
            if end > start:
                out.append({"start": start, "end": end})
            continue
        if w.builtin and not all(_position_fits(track, getattr(w, k)) for k in ("from_gate", "to_gate")):
            continue  # the built-in scenario on a track with fewer gates than its window names
        from_gate, to_gate = (_gate_of(track, getattr(w, k), f"{key}.{k}") for k in ("from_gate", "to_gate"))
        if (w.lap, from_gate) not in times:
            continue  # a lap that this race does not fly
        start = times[(w.lap, from_gate)]
        later = [t for (lap, gid), t in times.items() if gid == to_gate and t > start]
        end = min(later) if later else t_end
        out.append({"start": start, "end": end, "from_gate": from_gate, "to_gate": to_gate, "lap": w.lap})
    return out


def simulate_race(
    track: Track, scenario: Scenario | None = None, seed: int = 0, laps: int | None = None
) -> SimulatedRace:
    """Simulate a race over ``track``: true trajectory, sensors and passages (in memory)."""
    scenario = scenario or Scenario()
    laps = int(laps if laps is not None else track.laps)
    if not 1 <= laps <= MAX_LAPS:
        raise RacepathError(f"laps must be a whole number from 1 to {MAX_LAPS} (a track's limit), got {laps}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise RacepathError(f"seed must be a whole number >= 0, got {seed!r}")
    streams = np.random.SeedSequence(seed).spawn(9)  # the first 8 as before: a fault changes no other noise
    rng_traj, rng_wind, rng_beta, rng_imu, rng_ahrs, rng_baro, rng_tas, rng_gps, rng_faults = (
        np.random.default_rng(s) for s in streams
    )
    cfg = scenario.trajectory
    trajectory = build_trajectory(track, cfg, laps, rng_traj)
    flight = FlightModel.build(trajectory, Wind.random(scenario.wind, rng_wind), cfg, rng_beta)

    # high-rate truth; the IMU stamps are every (rate / imu.rate)-th sample of it
    decim = int(round(cfg.rate / scenario.imu.rate))
    n_imu = int(np.floor((trajectory.t_end - trajectory.t_start) * scenario.imu.rate)) + 1
    t_high = np.arange((n_imu - 1) * decim + 1) / cfg.rate + trajectory.t_start
    ev_high = flight.evaluate(t_high)
    imu_idx = np.arange(n_imu) * decim
    t_imu = t_high[imu_idx]
    ev = {k: v[imu_idx] for k, v in ev_high.items()}

    _check_flyable(ev_high["load"], t_high, find_passages(track, trajectory))
    imu_meas, imu_bias = sim_sensors.imu(t_imu, ev["specific_force"], ev["omega"], scenario.imu, rng_imu)
    bias_high = np.column_stack([np.interp(t_high, t_imu, imu_bias[:, i]) for i in range(6)])
    truth = _truth_table(ev, imu_bias)
    truth_high = _truth_table(ev_high, bias_high)

    passages = find_passages(track, trajectory)
    windows = resolve_windows(scenario, track, passages, float(t_imu[-1]))

    tele = pd.DataFrame({"time": t_imu})
    for i, name in enumerate(("ax", "ay", "az", "p", "q", "r")):
        tele[name] = imu_meas[:, i]
    euler = model.quaternion_to_euler(ev["quaternion"])
    for sensor, rng in (("ahrs", rng_ahrs), ("baro", rng_baro), ("tas", rng_tas)):
        step = int(round(scenario.imu.rate / getattr(scenario, sensor).rate))
        sel = np.zeros(n_imu, bool)
        sel[::step] = True
        if sensor == "ahrs":
            meas, slow = sim_sensors.ahrs(t_imu[sel], euler[sel], ev["load"][sel], scenario.ahrs, rng)
            for i, name in enumerate(("roll", "pitch", "yaw")):
                tele[name] = np.where(sel, 0.0, np.nan)
                tele.loc[sel, name] = meas[:, i]
                truth[f"ahrs_err_{name}"] = np.nan
                truth.loc[sel, f"ahrs_err_{name}"] = slow[:, i]
        elif sensor == "baro":
            meas, drift = sim_sensors.baro(t_imu[sel], -ev["position"][sel, 2], scenario.baro, rng)
            tele["baro_alt"] = np.nan
            tele.loc[sel, "baro_alt"] = meas
            truth["baro_drift"] = np.nan
            truth.loc[sel, "baro_drift"] = drift
        else:
            tele["tas"] = np.nan
            tele.loc[sel, "tas"] = sim_sensors.tas(ev["tas"][sel], scenario.tas, rng)

    gcfg = scenario.gps
    t_gps = np.arange(t_imu[0] + gcfg.time_offset, t_imu[-1], 1.0 / gcfg.rate)
    pos_gps = trajectory.position(t_gps)
    g = sim_sensors.gps(t_gps, pos_gps, [(w["start"], w["end"]) for w in windows], gcfg, rng_gps)
    fg = apply_faults(t_gps, g.measured, trajectory.position, gcfg.noise, gcfg.faults, rng_faults)
    missing = ~np.all(np.isfinite(fg.measured), axis=1)
    lla = track.origin.to_geodetic(np.nan_to_num(fg.measured))
    lla[missing] = np.nan
    gps_rows = pd.DataFrame({"time": t_gps, "gps_lat": lla[:, 0], "gps_lon": lla[:, 1], "gps_alt": lla[:, 2]})
    columns = list(TELEMETRY_COLUMNS)
    if gcfg.faults:  # the receiver's own quality figures, which a fault may or may not show
        gps_rows["gps_sats"] = np.where(missing, np.nan, fg.sats)
        gps_rows["gps_hdop"] = np.where(missing, np.nan, fg.hdop)
        columns += ["gps_sats", "gps_hdop"]
    tele = _merge_gps(tele, gps_rows)
    tele = tele[columns]
    gps_table = pd.DataFrame(
        {
            "time": t_gps,
            "north": pos_gps[:, 0], "east": pos_gps[:, 1], "down": pos_gps[:, 2],
            "meas_north": fg.measured[:, 0], "meas_east": fg.measured[:, 1], "meas_down": fg.measured[:, 2],
            "bias_north": g.bias[:, 0], "bias_east": g.bias[:, 1], "bias_down": g.bias[:, 2],
            "unreliable": g.unreliable, "outlier": g.outlier, "dropout": g.dropout | missing,
            "fault": fg.kind.astype(str),
        }
    )
    race = SimulatedRace(track, scenario, int(seed), laps, tele, truth, truth_high, passages, windows, gps_table,
                         trajectory=trajectory, flight=flight)
    race.meta = _meta(race)
    return race


def _merge_gps(tele: pd.DataFrame, gps_rows: pd.DataFrame) -> pd.DataFrame:
    """Put the GPS fixes on their own stamps: on an IMU row when the stamps coincide, else new rows."""
    imu_t = tele["time"].to_numpy()
    k = np.clip(np.searchsorted(imu_t, gps_rows["time"].to_numpy()), 0, len(imu_t) - 1)
    same = np.abs(imu_t[k] - gps_rows["time"].to_numpy()) < 1e-9
    tele = tele.copy()
    for c in [c for c in gps_rows.columns if c != "time"]:
        tele[c] = np.nan
        tele.loc[k[same], c] = gps_rows.loc[same, c].to_numpy()
    extra = gps_rows.loc[~same]
    if len(extra):
        tele = pd.concat([tele, extra], ignore_index=True).sort_values("time", kind="stable").reset_index(drop=True)
    return tele


def _meta(race: SimulatedRace) -> dict:
    th = race.truth_highrate
    speed = np.linalg.norm(race.trajectory.velocity(th["time"].to_numpy()), axis=1)
    return {
        "generator": "racepath simulate",
        "seed": race.seed,
        "laps": race.laps,
        "track": race.track.name,
        "duration": float(race.truth["time"].iloc[-1]),
        "rates": {
            "truth_highrate": race.scenario.trajectory.rate,
            "imu": race.scenario.imu.rate,
            "ahrs": race.scenario.ahrs.rate,
            "baro": race.scenario.baro.rate,
            "tas": race.scenario.tas.rate,
            "gps": race.scenario.gps.rate,
        },
        "gps_time_offset": race.scenario.gps.time_offset,
        "unreliable_gps": [dict(w) for w in race.unreliable_gps],
        "figures": {
            "max_load_g": float(th["load"].max()),
            "max_specific_force_g": float(np.linalg.norm(th[["A_x", "A_y", "A_z"]].to_numpy(), axis=1).max() / G0),
            "speed_min": float(speed.min()),
            "speed_max": float(speed.max()),
            "max_roll_rate_deg_s": float(np.degrees(np.abs(th["p"]).max())),
            "max_altitude": float(-th["z_E"].min()),
        },
        "scenario": race.scenario.to_dict(),
    }
