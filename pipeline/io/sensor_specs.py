"""Sensor specifications: the noise levels the filters assume (Q1 and R), like an instrument datasheet.

The paper sets "the diagonals of Q1 and R from information provided by
instrumentation".  These defaults are nominal datasheet-class figures for the
sensors of a race airplane's data logger, not values fitted to any recording:

=====================  ===========  =====================================================
key                    default      meaning and source
=====================  ===========  =====================================================
``accel_noise_density`` 0.0141      accelerometer white-noise density [m/s^2/sqrt(Hz)], per axis: a
                                    MEMS unit's noise plus engine/propeller vibration (0.10 m/s^2
                                    per sample at 50 Hz)
``gyro_noise_density`` 4.24e-4      gyro white-noise density [rad/s/sqrt(Hz)], per axis
                                    (0.003 rad/s = 0.17 deg/s per sample at 50 Hz)
``ahrs_roll_pitch``    1.0 deg      AHRS dynamic accuracy of roll and pitch (1 sigma)
``ahrs_yaw``           2.0 deg      AHRS dynamic accuracy of heading (1 sigma)
``baro``               1.5 m        barometric altitude noise incl. slow drift (1 sigma)
``tas``                1.0 m/s      pitot true airspeed noise (1 sigma)
``tas_wind``           3.5 m/s      unmodelled along-track wind, added to the TAS R (eq. 9
                                    has no wind): rms of a 5 m/s wind over random headings
``gps``                2.5 m        GPS horizontal noise per axis, open sky (1 sigma)
``gps_vertical``       5.0 m        GNSS height noise (1 sigma): twice ``gps``, as VDOP is 1.5-2 x HDOP
                                    with satellites above the horizon only; the altitude of a log
                                    without a baro (telemetry ``altitude: gps_alt``)
``gps_latency``        0.0 s        how late the logger stamps each GNSS fix after its measurement
                                    (a receiver's fix reaches the logger 50-200 ms after its epoch
                                    when the log stamps on arrival); the stamps are moved back by it
``gps_jammed``         250 m        GPS offset budget (1 sigma per axis) when jammed/spoofed: the
                                    stationary sigma of the IMM model 2's GPS offset states (robust
                                    profile, estimation.gps_offset): offsets of up to ~2.5 sigma =
                                    600 m, the class of a TV transmitter's jamming and of a
                                    spoofer's drag-off before it is flagged.  The paper profile keeps
                                    the paper's white x100 (25 m) and no offset whatever this says
``gps_jam_drift``      25 m/s       rms change of that offset over one second: under jamming the
                                    receiver's satellite set changes about every second as weak
                                    signals drop in and out of lock, each change moving the fix by a
                                    fresh pseudorange error x HDOP (~ gps_jammed_noise); a spoofer
                                    dragging faster is caught by the gate and the sequential test.
                                    Gives the correlation time tau = 2 gps_jammed^2 / drift^2 = 200 s.
                                    gps_jammed or gps_jam_drift 0: no offset states (model 2 white)
``gps_jammed_noise``   25 m         white GPS noise (1 sigma per axis) on top of the offset when
                                    jammed: the code-tracking jitter of a receiver near loss of lock
                                    (delay-lock loop, 1 chip spacing, 1 Hz loop bandwidth at a
                                    C/N0 of 25 dB-Hz: 293 m x sqrt(1/(2 x 316)) = 12 m per
                                    pseudorange) times an HDOP of 2; the paper's model 2 (x100)
``innovation_gate``    5.0 sigma    innovation gate of the robust profile: a sample whose
                                    normalised innovation exceeds the n-sigma chi-square quantile
                                    is rejected (PX4 EKF2's default gate for GPS position is
                                    5 sigma); the paper profile has no gate
``gps_consistency_window`` 1.0 s   window of the sequential GPS test of the robust profile (mean
                                    innovation over it, estimation.gps_monitor): the time over which
                                    the aided speed error (1-3 m/s) moves the dead-reckoned position by
                                    about the GPS sigma, so that a consistent filter's innovations stay
                                    white over it; also the memory of an alarm, and after dead reckoning
                                    (no fix taken for longer than it) GPS is re-acquired only once half of
                                    it is consistent in the mean (0: off)
``gps_hdop_nominal``   1.0          open-sky HDOP of the receiver: when the log has ``gps_hdop``,
                                    the robust profile gives a fix sigma gps x max(HDOP / this, 1)
                                    (horizontal error = HDOP x range error); < 4 sats: no fix
``accel_bias_turn_on`` 0.2 m/s^2    accelerometer turn-on bias (1 sigma, per axis): ~20 mg, the
                                    offset class of industrial MEMS accelerometers; the prior
                                    sigma of the accelerometer-bias states (P0)
``gyro_bias_turn_on``  0.0087 rad/s gyro turn-on bias (1 sigma, per axis): 0.5 deg/s, the
                                    zero-rate-offset class of industrial MEMS gyros; P0 of the
                                    gyro-bias states
``ahrs_turn_error``    5.0 deg      AHRS error (1 sigma, every axis) in a sustained high-g turn:
                                    its accelerometer-gravity correction mistakes the turn's
                                    load for gravity
``ahrs_turn_onset``    2.0 g        load factor above which that error builds up ...
``ahrs_turn_full``     6.0 g        ... reaching ``ahrs_turn_error`` at this load factor
``ahrs_time_constant`` 3.0 s        time constant of the AHRS error build-up / recovery (its
                                    gravity-correction gain); also the error's correlation time
``baro_offset``        2.0 m        baro zero-setting offset, static-port position error (1 sigma)
``baro_drift``         0.01 m/s     baro drift (weather, temperature), 1 sigma, over the flight.
                                    Robust profile: offset and drift are one error per flight, not
                                    white: the baro R is ``baro`` alone and their variance is added
                                    to the estimate's vertical variance (``baro_bias_variance``);
                                    the paper profile keeps the white budget ``baro_sigma``
``wind_speed``         6.0 m/s      steady wind assumed for TAS: a race is flown in light wind
``wind_gust``          1.5 m/s      gusts, 1 sigma per horizontal axis
``wind_time_constant`` 0.0 s        correlation time of the along-track wind for its white
                                    equivalent; 0 = white (measured: 4 s, the time to turn
                                    ~90 deg, discards the TAS and lets the dead-reckoned speed
                                    drift in jammed windows; docs/estimation.md).  Paper profile
                                    only (no wind states)
``wind_gust_length``   150 m        turbulence length scale of the gusts (robust profile, wind
                                    states): Dryden (MIL-F-8785C) low altitude, L_u = h /
                                    (0.177 + 0.000823 h)^1.2 ft at a race height h = 80-100 ft
                                    (25-30 m) gives 133-154 m.  The airplane flies through it:
                                    the gust correlation time is L_u / airspeed (~2 s at 75 m/s)
``wind_walk``          0.087        random walk of the wind states [m/s/sqrt(s)] (robust
                                    profile): the mean wind changes by about one gust sigma
                                    (1.5 m/s) over a 5-minute race session, 1.5/sqrt(300)
``accel_scale_error``  0.005        unmodelled specific-force error of the IMU as a fraction of the
                                    load, per axis: scale factor 0.5 % and cross-axis sensitivity
                                    0.5 % (the datasheet class of factory-calibrated MEMS IMUs),
                                    neither estimated by the bias states (robust profile)
``gyro_scale_error``   0.005        the same for the gyro: scale factor and cross-axis sensitivity, a fraction
                                    of the rotation rate, per axis (robust profile, ``attitude_walk``)
``manoeuvre_time``     3.0 s        duration of a race turn (a 180 deg turn at 8-12 g and 80 m/s takes
                                    pi V / (n g) = 2-3 s): the correlation time of the velocity error
                                    that error leaves (robust profile, ``velocity_error``)
=====================  ===========  =====================================================

Velocity and position process noise (robust profile: the velocity-error states; docs/estimation.md,
"Dead-reckoning growth", "The velocity error as states"). Eq. (7) is exact kinematics and the IMU's white
noise is Q1; what the IMU does not measure is its scale-factor and cross-axis error, a fixed matrix S
(entries of sigma s = ``accel_scale_error``) times the specific force f. Per axis its variance is s^2 (f_i^2
+ sum_j f_j^2) = s^2 |f|^2 whatever the load's direction (the same for u, v and w: the vertical load of a
turn is measured, only its scale error is not). Integrated over a manoeuvre it is S times the velocity
*change*: a velocity error bounded by s |dv| (a 180 deg turn reverses the velocity, |dv| = 2 V at the
airspeed V), which the next turn back takes away; over a dead-reckoned gap the position error is S (p - p0 -
v0 t), about s V t. Not a random walk (the paper's Q2 and the last version's a^2 T, whose position sigma
grows as t^1.5: 50 m after 24 s of a held-out jam against a 10 m real error), but a first-order Gauss-Markov
velocity error (``velocity_error``): sigma_v = 2 s V per axis (0.8 m/s at 80 m/s), correlation time tau =
``manoeuvre_time``, carried by three filter states that feed the position (estimation.velocity_error,
exactly discretised at any logger rate). Its position error has the variance 2 sigma_v^2 tau^2 (t / tau - 1
+ exp(-t / tau)); over 10-30 s it is within 30 % of the constant-S growth s V t (5.2 / 8.1 / 10.2 m against
4.0 / 8.0 / 12.0 m per axis at 80 m/s). (Before the states, its long-time bound 2 sigma_v^2 tau t, a
position random walk, stood in for it: the same growth, but white over a GPS interval, so a fix corrected
the position and little of the velocity.) Not modelled: the scale error times the gravity whose body
direction a bank turns (s g T = 0.15 m/s per turn, 4 % of sigma_v^2). The body velocities u, v, w and the
position get no walk of their own (a floor, ``estimate.Q2_FLOOR``): their error is the bounded one above,
and the TAS, the baro and the GPS hold them.

Attitude process noise (robust profile, Q2 of the quaternion): the gyro's white noise is Q1 and its bias
the bias states; unmodelled is again its scale-factor and cross-axis error, sigma
``gyro_scale_error`` per axis times the rotation: over a 180 deg turn the body turns by pi about its
pitch axis (the roll into the bank and out of it cancel), an attitude error of sigma_a = s pi = 0.9
deg per axis, bounded and reset by the next turn (Gauss-Markov, tau = ``manoeuvre_time``).  Its driving
noise 2 sigma_a^2 / tau = 1.6e-4 rad^2/s (``attitude_walk``, 0.73 deg/sqrt(s)) is the quaternion's
random walk; the AHRS holds the level the decay would.  A rotation's angle variance per axis is 4 x that
of each quaternion component, so each component gets a quarter of it per second (the paper's 16e-6
per 50 Hz step is 3.2 deg/sqrt(s), 20 x more, and through the heading it was the largest term of the
dead-reckoned position sigma).  Not modelled: the gyro's g-sensitivity (MEMS 0.01-0.1 deg/s/g).

Wind states (robust profile, ``estimation.model.WIND``): the states follow the *mean* wind (a random
walk of density ``wind_walk``, prior sigma ``wind_speed`` per axis: a 99 % circle of 3 x 6 = 18 m/s);
the TAS R is the pitot's noise plus the gusts the states do not follow (``wind_gust`` along track,
correlated over L_u / airspeed), as their white equivalent (``tas_gust_sigma``).  No steady-wind
inflation: the steady wind is the state.

``tas_wind`` is not free: ``tas_wind_sigma()`` derives it from ``wind_speed`` and ``wind_gust``
(rms along-track component of a steady wind over uniform headings, wind/sqrt 2, plus the gusts).
Errors that are correlated in time (AHRS turn error; the wind if ``wind_time_constant`` > 0) are given to the
filter as their white-noise equivalent at the sensor's rate (``white_equivalent``): a
first-order Gauss-Markov error of variance s^2 and correlation time tau has the low-frequency
power of a white sequence of variance s^2 (2 tau f) at f samples per second; assimilating it
with s^2 alone would count the same error 2 tau f times (docs/estimation.md, "Tuning from the
sensor specs").

A YAML file with any subset of these keys (angles in degrees) overrides them:
``racepath run --sensors specs.yaml``.  Every value is a number >= 0; a sensor's noise, a noise density,
``innovation_gate`` and ``gps_hdop_nominal`` must be > 0 (``POSITIVE``: no sensor is exact), ``gps_latency``
at most 1 s (``MAX_GPS_LATENCY``) and ``ahrs_turn_full`` above ``ahrs_turn_onset``; errors name the key.
Camera fixes carry their own covariance
from the vision stage.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.strict_yaml import brief, finite_number, read_yaml


@dataclass(frozen=True)
class SensorSpecs:
    accel_noise_density: float = 0.10 / np.sqrt(50.0)  # m/s^2/sqrt(Hz): 0.10 m/s^2 per sample at 50 Hz
    gyro_noise_density: float = 0.003 / np.sqrt(50.0)  # rad/s/sqrt(Hz): 0.003 rad/s per sample at 50 Hz
    ahrs_roll_pitch: float = 1.0  # deg
    ahrs_yaw: float = 2.0  # deg
    baro: float = 1.5  # m
    tas: float = 1.0  # m/s
    tas_wind: float | None = None  # m/s; None: derived from wind_speed and wind_gust
    gps: float = 2.5  # m
    gps_vertical: float = 5.0  # m, GNSS height 1 sigma (VDOP ~ 2 HDOP): the altitude without a baro
    gps_latency: float = 0.0  # s, the GNSS fixes are stamped this late (subtracted from their stamps)
    gps_jammed: float = 250.0  # m, 1 sigma per axis of the jamming offset (IMM model 2 of the robust profile)
    gps_jam_drift: float = 25.0  # m/s, rms change of the jamming offset over 1 s
    gps_jammed_noise: float = 25.0  # m, white GPS noise per axis when jammed (model 2)
    innovation_gate: float = 5.0  # sigma (robust profile)
    gps_consistency_window: float = 1.0  # s, sequential GPS test (robust profile)
    gps_hdop_nominal: float = 1.0  # HDOP at which the GPS sigma is ``gps`` (robust profile scales by HDOP)
    accel_bias_turn_on: float = 0.2  # m/s^2, 1 sigma
    gyro_bias_turn_on: float = 0.0087  # rad/s, 1 sigma (0.5 deg/s)
    ahrs_turn_error: float = 5.0  # deg, 1 sigma at full load
    ahrs_turn_onset: float = 2.0  # g
    ahrs_turn_full: float = 6.0  # g
    ahrs_time_constant: float = 3.0  # s
    baro_offset: float = 2.0  # m
    baro_drift: float = 0.01  # m/s
    wind_speed: float = 6.0  # m/s
    wind_gust: float = 1.5  # m/s
    wind_time_constant: float = 0.0  # s (0: white)
    wind_gust_length: float = 150.0  # m, Dryden low-altitude turbulence length scale at 25-30 m
    wind_walk: float = 1.5 / np.sqrt(300.0)  # m/s/sqrt(s): the mean wind drifts one gust sigma in 5 min
    accel_scale_error: float = 0.005  # fraction of the load, per axis: scale factor and cross-axis each
    gyro_scale_error: float = 0.005  # fraction of the rate, per axis: scale factor and cross-axis each
    manoeuvre_time: float = 3.0  # s

    def Q1(self, rate: float) -> np.ndarray:
        """Input noise covariance per IMU sample at ``rate`` Hz (the paper's Q1): density^2 x rate.

        White noise of density N sampled at f Hz has a per-sample variance N^2 f; the filter holds
        each sample over 1/f, so the velocity error it induces per second, N^2, is the same at
        50, 100 or 400 Hz (the paper states Q1 per sample of its 50 Hz logger).
        """
        return np.diag(np.r_[np.full(3, self.accel_noise_density**2), np.full(3, self.gyro_noise_density**2)]) * rate

    def tas_wind_sigma(self) -> float:
        """Along-track wind sigma [m/s]: steady ``wind_speed`` over uniform headings (rms wind/sqrt 2) + gusts."""
        if self.tas_wind is not None:
            return float(self.tas_wind)
        return float(np.hypot(self.wind_speed / np.sqrt(2.0), self.wind_gust))

    def tas_gust_sigma(self, airspeed: float, rate: float) -> float:
        """Per-sample sigma [m/s] of the gusts in the TAS at ``rate`` Hz when the wind states carry the mean wind.

        The along-track gust (``wind_gust``) is correlated over tau = ``wind_gust_length`` / airspeed
        (frozen turbulence flown through at the airspeed): :func:`white_equivalent` of it.
        """
        tau = self.wind_gust_length / max(float(airspeed), 1.0)
        return float(white_equivalent(self.wind_gust, tau, rate))

    def wind_P0(self) -> np.ndarray:
        """Prior variances (2,) of the wind states w_N, w_E: ``wind_speed`` per axis, zero mean (unknown direction)."""
        return np.full(2, self.wind_speed**2)

    def wind_Q(self, period: float) -> np.ndarray:
        """Random-walk variances (2,) of the wind states over ``period`` s: ``wind_walk``^2 x period."""
        return np.full(2, self.wind_walk**2 * period)

    def velocity_error(self, airspeed: float) -> tuple[float, float]:
        """(sigma [m/s] per axis, tau [s]) of the Gauss-Markov velocity error of the IMU's scale and cross-axis
        error (module doc): sigma = 2 ``accel_scale_error`` x ``airspeed`` (a 180 deg turn's velocity change),
        tau = ``manoeuvre_time``."""
        return 2.0 * self.accel_scale_error * max(float(airspeed), 0.0), float(self.manoeuvre_time)

    def attitude_walk(self) -> float:
        """Attitude random-walk density q [rad^2/s] per axis (robust profile): 2 sigma^2 / tau, the driving noise of
        the Gauss-Markov attitude error the gyro's scale and cross-axis error leaves, sigma = ``gyro_scale_error``
        x pi (a 180 deg turn's rotation; the roll into the bank and out of it cancel), tau = ``manoeuvre_time``;
        the AHRS holds its level, which the Gauss-Markov decay would (module doc)."""
        sigma = self.gyro_scale_error * np.pi
        return float(2.0 * sigma * sigma / max(self.manoeuvre_time, 1e-9))

    def gps_offset(self) -> tuple[float, float]:
        """(sigma [m], tau [s]) of the jamming offset, a first-order Gauss-Markov process.

        Its increment over dt << tau has variance 2 sigma^2 dt / tau; setting that to
        ``gps_jam_drift``^2 x dt (the rms change per second) gives tau = 2 sigma^2 / drift^2.
        """
        return float(self.gps_jammed), float(2.0 * self.gps_jammed**2 / max(self.gps_jam_drift, 1e-9) ** 2)

    def bias_P0(self) -> np.ndarray:
        """Prior variances (6,) of the accelerometer and gyro bias states from the turn-on biases."""
        return np.r_[np.full(3, self.accel_bias_turn_on**2), np.full(3, self.gyro_bias_turn_on**2)]

    def baro_sigma(self, duration: float) -> float:
        """Baro R budget [m]: white noise, offset and the drift over half the flight (rms of a linear drift)."""
        return float(np.sqrt(self.baro**2 + self.baro_offset**2 + (self.baro_drift * duration / np.sqrt(3.0)) ** 2))

    def baro_bias_variance(self, elapsed) -> np.ndarray:
        """Variance [m^2] of the baro's slow error ``elapsed`` s after the log starts: offset + drift x elapsed.

        The zero-setting/static-port offset is one constant and the drift one rate per flight, not
        white noise: the filter's altitude follows baro + that error (the baro is the only vertical
        position reference), so the robust profile assimilates the baro with its white noise only and
        adds this variance to the estimate's vertical variance (a "consider" parameter with
        sensitivity 1, common to the forward and backward filters, hence added after the fusion).
        """
        elapsed = np.asarray(elapsed, dtype=float)
        return self.baro_offset**2 + (self.baro_drift * elapsed) ** 2

    def ahrs_turn_sigma(self, t: np.ndarray, load: np.ndarray) -> np.ndarray:
        """AHRS turn error sigma [rad] (n,) at stamps t from the measured load factor |A|/g (n,).

        The load factor is passed through the AHRS's own first-order lag (``ahrs_time_constant``)
        so the error builds up over a sustained turn and relaxes after it; the sigma grows
        linearly from 0 at ``ahrs_turn_onset`` to ``ahrs_turn_error`` at ``ahrs_turn_full``.
        """
        t = np.asarray(t, dtype=float)
        load = np.asarray(load, dtype=float)
        if len(load) < 2:
            return np.zeros(len(load))
        a = float(np.exp(-np.median(np.diff(t)) / self.ahrs_time_constant))  # exact lag at the median step
        from scipy.signal import lfilter  # here: scipy.signal costs every command ~1 s of start-up

        lag = lfilter([1.0 - a], [1.0, -a], load, zi=[a * load[0]])[0]
        span = max(self.ahrs_turn_full - self.ahrs_turn_onset, 1e-9)
        return np.radians(self.ahrs_turn_error) * np.clip((lag - self.ahrs_turn_onset) / span, 0.0, 1.0)

    def ahrs_cov(self) -> np.ndarray:
        """Covariance (3, 3) of the AHRS [roll pitch yaw] in rad^2."""
        s = np.radians([self.ahrs_roll_pitch, self.ahrs_roll_pitch, self.ahrs_yaw])
        return np.diag(s**2)


# Keys that cannot be 0: a sensor's noise (no sensor is exact: R = 0 trusts it absolutely and leaves the
# innovation covariance singular), a noise density (Q1 = 0: the IMU taken as perfect), and the divisors.
_SENSOR_NOISE = "no sensor is exact: 0 makes the filters trust it absolutely"
POSITIVE = {
    **dict.fromkeys(("accel_noise_density", "gyro_noise_density", "ahrs_roll_pitch", "ahrs_yaw", "baro", "tas",
                     "gps", "gps_vertical", "gps_jammed_noise"), _SENSOR_NOISE),
    "innovation_gate": "a gate of 0 sigma rejects every sample",
    "gps_hdop_nominal": "the fix sigma is gps x HDOP / gps_hdop_nominal",
}
# The latest a GNSS fix reaches a logger: within one fix period of its epoch, 1 s at 1 Hz (the slowest
# receiver, also the stamps' reorder window, pipeline.io.stamps).  A larger "latency" moves every fix past
# the flight and is a clock offset between the receiver and the logger, not a latency.
MAX_GPS_LATENCY = 1.0


def load_specs(path: str | Path | None) -> SensorSpecs:
    """The defaults, overridden by the keys of a YAML file; unknown keys and bad values are errors."""
    if path is None:
        return SensorSpecs()
    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise RacepathError(f"{path}: expected a mapping of sensor noise levels")
    fields = {f.name for f in dataclasses.fields(SensorSpecs)}
    values = {}
    for key, value in data.items():
        if key not in fields:
            raise RacepathError(f"{path}: unknown key '{key}' (allowed: {', '.join(sorted(fields))})")
        number = finite_number(value)
        if number is None or number < 0:
            raise RacepathError(f"{path}: key '{key}' must be a non-negative number, got {brief(value)}")
        if number == 0 and key in POSITIVE:
            raise RacepathError(f"{path}: key '{key}' must be > 0, got 0 ({POSITIVE[key]})")
        values[key] = number
    specs = SensorSpecs(**values)
    if specs.gps_latency > MAX_GPS_LATENCY:
        raise RacepathError(
            f"{path}: key 'gps_latency' = {specs.gps_latency:g} s, more than {MAX_GPS_LATENCY:g} s: "
            "a receiver delivers each fix within its own fix period (1 s at 1 Hz, the slowest); "
            "more is a clock offset of the log")
    if specs.ahrs_turn_full <= specs.ahrs_turn_onset:
        raise RacepathError(f"{path}: key 'ahrs_turn_full' = {specs.ahrs_turn_full:g} g must exceed "
                            f"'ahrs_turn_onset' = {specs.ahrs_turn_onset:g} g (the error grows between them)")
    return specs


def white_equivalent(sigma, tau: float, rate: float):
    """Per-sample sigma of white noise with the low-frequency power of a Gauss-Markov error (sigma, tau).

    A first-order Gauss-Markov error of variance sigma^2 and correlation time tau, sampled at
    ``rate`` Hz, has the spectral density 2 sigma^2 tau at low frequency, the density of a white
    sequence of variance sigma^2 (2 tau rate); a filter that assimilates every sample must use
    the latter, or it counts one error 2 tau rate times.  Never below sigma itself.
    """
    return np.asarray(sigma, dtype=float) * np.sqrt(max(2.0 * tau * rate, 1.0))
