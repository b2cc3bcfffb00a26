"""Estimator tests on flights of the SITL plant, with sensors synthesised here from its ground truth.

The sensor models below are this file's own (white noise plus random-walk biases with the SITL
default figures), not ``sitl.sensors``: IMU, magnetometer and baro at 250 Hz, GPS at 10 Hz.
Attitude error is the angle of ``q_est⁻¹ ⊗ q_true``; RMS figures skip a 5 s convergence window.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymap3d
import pytest

from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.environment import earth_field_enu_gauss, isa_pressure_hpa
from autopilot.estimation import Estimator, EstimatorConfig, EstimatorStatus
from autopilot.estimation._history import DeltaVelocityHistory
from autopilot.estimation.attitude import AttitudeMekf, align_triad
from autopilot.estimation.position import PositionKf
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample, TrajectorySetpoint, VehicleState
from autopilot.rotation import (
    Quat,
    Vec3,
    euler_to_quat,
    mat_t_vec,
    quat_conjugate,
    quat_multiply,
    quat_to_euler,
    quat_to_matrix,
    wrap_pi,
)
from sitl.dynamics import Plant
from sitl.inprocess import fly

HOME = (47.397742, 8.545594, 488.0)
IMU_DT_US = 4000  # 250 Hz: IMU, magnetometer and baro
GPS_EVERY = 25  # every 25th IMU period: 10 Hz
CONVERGENCE_S = 5.0

ACCEL_DENSITY = 2.0e-3  # m/s²/√Hz
ACCEL_BIAS_RW = 3.0e-4  # m/s³/√Hz
GYRO_DENSITY = 1.8e-4  # rad/s/√Hz
GYRO_BIAS_RW = 2.0e-5  # rad/s²/√Hz
MAG_SIGMA_GAUSS = 0.002
BARO_SIGMA_HPA = 0.012
GPS_SIGMA_H_M = 0.1
GPS_SIGMA_V_M = 0.2
GPS_VEL_SIGMA_M_S = 0.03
GYRO_BIAS0 = (0.002, -0.003, 0.0015)  # turn-on biases [rad/s], [m/s²]
ACCEL_BIAS0 = (0.03, -0.02, 0.05)

Sample = ImuSample | MagSample | BaroSample | GpsSample


@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth of one IMU period (ENU/FLU as in the plant)."""

    pos_enu_m: Vec3
    vel_enu_m_s: Vec3
    q_enu_flu: Quat
    rate_flu_rad_s: Vec3
    specific_force_flu_m_s2: Vec3


# --- truth ---------------------------------------------------------------------------------------------


def hover_truth(duration_s: float, yaw_rad: float = math.radians(30.0)) -> list[Truth]:
    """The X quad at 10 m with all rotors at hover speed (motor lag settled), stepped by the plant."""
    vehicle = load_builtin_vehicle(Frame.X)
    plant = Plant(vehicle)
    w = vehicle.hover_rotor_speed_rad_s
    state = plant.initial_state((0.0, 0.0, 10.0), yaw_rad=yaw_rad, rotor_speed_rad_s=(w, w, w, w))
    out = []
    for _ in range(round(duration_s * 1e6 / IMU_DT_US)):
        out.append(
            Truth(
                state.pos_enu_m,
                state.vel_enu_m_s,
                state.q_enu_flu,
                state.rate_flu_rad_s,
                state.specific_force_flu_m_s2,
            )
        )
        state = plant.advance(state, (w, w, w, w), IMU_DT_US * 1e-6)
    return out


def figure_eight_truth(duration_s: float) -> list[Truth]:
    """A figure-eight (16 m × 8 m, ±1.5 m in height, 14 s period) with yaw swinging ±69°, flown by
    the cascade on the plant's truth; the amplitude ramps up over the first 4 s."""
    vehicle = load_builtin_vehicle(Frame.X)
    plant = Plant(vehicle)
    w_h = vehicle.hover_rotor_speed_rad_s
    initial = plant.initial_state((0.0, 0.0, 10.0), rotor_speed_rad_s=(w_h, w_h, w_h, w_h))
    om = 2.0 * math.pi / 14.0
    ax_m, ay_m, az_m, yaw_amp = 8.0, 4.0, 1.5, 1.2

    def schedule(t: float) -> TrajectorySetpoint:
        k = min(1.0, t / 4.0)
        s1, c1, s2, c2 = math.sin(om * t), math.cos(om * t), math.sin(2 * om * t), math.cos(2 * om * t)
        return TrajectorySetpoint(
            0,
            pos_enu_m=(k * ax_m * s1, k * ay_m * s2, 10.0 + k * az_m * s1),
            vel_enu_m_s=(k * ax_m * om * c1, k * 2 * ay_m * om * c2, k * az_m * om * c1),
            acc_enu_m_s2=(-k * ax_m * om**2 * s1, -k * 4 * ay_m * om**2 * s2, -k * az_m * om**2 * s1),
            yaw_rad=k * yaw_amp * math.sin(0.5 * om * t),
        )

    log = fly(vehicle, schedule, duration_s, initial=initial)
    return [
        Truth(
            s.state.pos_enu_m,
            s.state.vel_enu_m_s,
            s.state.q_enu_flu,
            s.state.rate_flu_rad_s,
            s.state.specific_force_flu_m_s2,
        )
        for s in log
    ]


@pytest.fixture(scope="module")
def hover60() -> list[Truth]:
    return hover_truth(60.0)


@pytest.fixture(scope="module")
def hover20() -> list[Truth]:
    return hover_truth(20.0)


@pytest.fixture(scope="module")
def figure_eight() -> list[Truth]:
    return figure_eight_truth(40.0)


# --- sensors ---------------------------------------------------------------------------------------------


def sensor_stream(
    truth: Sequence[Truth],
    seed: int,
    *,
    gps_delay_steps: int = 0,
    home: tuple[float, float, float] = HOME,
) -> list[list[Sample]]:
    """Per IMU period, the samples taken then: IMU, magnetometer, baro, and every 10th a GPS fix
    (delivered ``gps_delay_steps`` periods after its timestamp); truth ENU is relative to ``home``."""
    rng = np.random.default_rng(seed)
    n = len(truth)
    dt_s = IMU_DT_US * 1e-6
    accel_bias = np.asarray(ACCEL_BIAS0) + np.cumsum(
        rng.normal(0, ACCEL_BIAS_RW * math.sqrt(dt_s), (n, 3)), 0
    )
    gyro_bias = np.asarray(GYRO_BIAS0) + np.cumsum(rng.normal(0, GYRO_BIAS_RW * math.sqrt(dt_s), (n, 3)), 0)
    accel = np.array([t.specific_force_flu_m_s2 for t in truth]) + accel_bias
    accel += rng.normal(0, ACCEL_DENSITY / math.sqrt(dt_s), (n, 3))
    gyro = np.array([t.rate_flu_rad_s for t in truth]) + gyro_bias
    gyro += rng.normal(0, GYRO_DENSITY / math.sqrt(dt_s), (n, 3))
    field = earth_field_enu_gauss(*home)
    mag = np.array([mat_t_vec(quat_to_matrix(t.q_enu_flu), field) for t in truth])
    mag += rng.normal(0, MAG_SIGMA_GAUSS, (n, 3))
    baro = np.array([isa_pressure_hpa(home[2] + t.pos_enu_m[2]) for t in truth])
    baro += rng.normal(0, BARO_SIGMA_HPA, n)
    gps_pos_noise = rng.normal(0, 1, (n, 3)) * np.array([GPS_SIGMA_H_M, GPS_SIGMA_H_M, GPS_SIGMA_V_M])
    gps_vel_noise = rng.normal(0, GPS_VEL_SIGMA_M_S, (n, 3))
    out: list[list[Sample]] = [[] for _ in range(n)]
    for k, t in enumerate(truth):
        t_us = 1000 + k * IMU_DT_US
        a, g, m = accel[k].tolist(), gyro[k].tolist(), mag[k].tolist()
        out[k] += [
            ImuSample(t_us, (a[0], a[1], a[2]), (g[0], g[1], g[2])),
            MagSample(t_us, (m[0], m[1], m[2])),
            BaroSample(t_us, float(baro[k]), 15.0),
        ]
        if k % GPS_EVERY == 0 and k + gps_delay_steps < n:
            p = np.asarray(t.pos_enu_m) + gps_pos_noise[k]
            lat, lon, alt = pymap3d.enu2geodetic(p[0], p[1], p[2], *home)
            v = (np.asarray(t.vel_enu_m_s) + gps_vel_noise[k]).tolist()
            fix = GpsSample(
                t_us,
                float(lat),
                float(lon),
                float(alt),
                (v[0], v[1], v[2]),
                GPS_SIGMA_H_M,
                GPS_SIGMA_V_M,
                3,
                12,
            )
            out[k + gps_delay_steps].append(fix)
    return out


def feed(est: Estimator, sample: Sample) -> None:
    if isinstance(sample, ImuSample):
        est.on_imu(sample)
    elif isinstance(sample, MagSample):
        est.on_mag(sample)
    elif isinstance(sample, BaroSample):
        est.on_baro(sample)
    else:
        est.on_gps(sample)


def run(est: Estimator, stream: Sequence[Sequence[Sample]]) -> list[VehicleState]:
    """Feed the stream; the state after each IMU period."""
    states = []
    for samples in stream:
        for s in samples:
            feed(est, s)
        states.append(est.state())
    return states


def attitude_error_deg(q_est: Quat, q_true: Quat) -> float:
    d = quat_multiply(quat_conjugate(q_est), q_true)
    return math.degrees(2.0 * math.acos(min(1.0, abs(d[0]))))


@dataclass(frozen=True, slots=True)
class Errors:
    pos_rms_m: float
    att_rms_deg: float
    att_max_deg: float
    vel_rms_m_s: float


def errors(states: Sequence[VehicleState], truth: Sequence[Truth], skip_s: float = CONVERGENCE_S) -> Errors:
    k0 = round(skip_s * 1e6 / IMU_DT_US)
    pos = np.array([s.pos_enu_m for s in states[k0:]]) - np.array([t.pos_enu_m for t in truth[k0:]])
    vel = np.array([s.vel_enu_m_s for s in states[k0:]]) - np.array([t.vel_enu_m_s for t in truth[k0:]])
    att = np.array(
        [attitude_error_deg(s.q_enu_flu, t.q_enu_flu) for s, t in zip(states, truth, strict=True)][k0:]
    )
    return Errors(
        pos_rms_m=float(np.sqrt(np.mean(np.sum(pos**2, axis=1)))),
        att_rms_deg=float(np.sqrt(np.mean(att**2))),
        att_max_deg=float(att.max()),
        vel_rms_m_s=float(np.sqrt(np.mean(np.sum(vel**2, axis=1)))),
    )


def estimator_at_home() -> Estimator:
    est = Estimator()
    est.set_origin(*HOME)
    return est


# --- (a) hover ---------------------------------------------------------------------------------------------


def test_hover_60s_meets_accuracy(hover60: list[Truth]) -> None:
    est = estimator_at_home()
    states = run(est, sensor_stream(hover60, seed=1))
    err = errors(states, hover60)
    print(f"hover: {err}")
    assert err.pos_rms_m <= 0.15
    assert err.att_rms_deg <= 1.0
    st = est.status()
    assert st.attitude_initialised
    assert st.position_initialised
    assert st.accel_rejected == st.mag_rejected == st.gps_pos_rejected == st.baro_rejected == 0
    # the gyro bias (turn-on value plus 60 s of random walk, ~1e-4) is learnt to a fraction of itself
    assert np.allclose(st.gyro_bias_flu_rad_s, GYRO_BIAS0, atol=5e-4)
    assert st.accel_bias_z_m_s2 == pytest.approx(ACCEL_BIAS0[2], abs=0.02)
    assert all(0.0 < s < 0.15 for s in st.pos_std_enu_m)


# --- (b) dynamic flight -------------------------------------------------------------------------------------


def test_figure_eight_is_dynamic(figure_eight: list[Truth]) -> None:
    """Guard the test flight itself: fast, tilted, turning (else (b) would test a hover again)."""
    speed = max(math.dist(t.vel_enu_m_s, (0.0, 0.0, 0.0)) for t in figure_eight)
    tilt = max(math.degrees(math.acos(quat_to_matrix(t.q_enu_flu)[8])) for t in figure_eight)
    yaw = [quat_to_euler(t.q_enu_flu)[2] for t in figure_eight]
    assert speed > 4.0
    assert tilt > 15.0
    assert max(yaw) - min(yaw) > math.radians(120.0)


@pytest.mark.parametrize("gps_delay_steps", [0, 25])
def test_figure_eight_tracked(figure_eight: list[Truth], gps_delay_steps: int) -> None:
    """Also with GPS delivered 100 ms after its timestamp (propagated with the IMU history)."""
    est = estimator_at_home()
    states = run(est, sensor_stream(figure_eight, seed=2, gps_delay_steps=gps_delay_steps))
    err = errors(states, figure_eight)
    print(f"figure eight, GPS delay {gps_delay_steps * IMU_DT_US / 1000:.0f} ms: {err}")
    assert err.pos_rms_m <= 0.3
    assert err.att_rms_deg <= 2.0
    st = est.status()
    assert st.tilt_aid_fused > 50
    assert st.gps_pos_rejected == st.gps_vel_rejected == 0


# --- (c) yaw alignment --------------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 180.0, -135.0])
def test_yaw_initialised_from_mag(yaw_deg: float) -> None:
    truth = hover_truth(8.0, yaw_rad=math.radians(yaw_deg))
    est = estimator_at_home()
    states = run(est, sensor_stream(truth, seed=3))
    assert est.status().attitude_initialised
    yaw_err = [
        math.degrees(abs(wrap_pi(quat_to_euler(s.q_enu_flu)[2] - quat_to_euler(t.q_enu_flu)[2])))
        for s, t in zip(states, truth, strict=True)
    ]
    print(f"yaw {yaw_deg}: first {yaw_err[0]:.2f}°, max after 1 s {max(yaw_err[250:]):.2f}°")
    assert yaw_err[0] <= 2.0  # aligned on the first accel+mag pair, not converging from 0
    assert max(yaw_err[250:]) <= 2.0
    assert errors(states, truth, skip_s=1.0).att_max_deg <= 2.0


def test_align_triad_exact() -> None:
    field = earth_field_enu_gauss(*HOME)
    for roll, pitch, yaw in [(0.0, 0.0, 0.0), (0.3, -0.2, 2.5), (-0.5, 0.4, -1.0), (0.1, 0.1, math.pi)]:
        q = euler_to_quat(roll, pitch, yaw)
        R = quat_to_matrix(q)
        f = mat_t_vec(R, (0.0, 0.0, 9.80665))
        q_est = align_triad(f, mat_t_vec(R, field), field)
        assert q_est is not None
        assert attitude_error_deg(q_est, q) < 1e-6
    assert align_triad((0.0, 0.0, 0.0), field, field) is None


def test_declination_follows_the_origin() -> None:
    """Far from the default magnetic reference, an attitude aligned before any fix is turned by the
    declination change when the first fix (3 s in) becomes the origin; with ``set_origin`` first it
    is right from the start."""
    sydney = (-33.87, 151.21, 40.0)
    decl = [math.atan2(*earth_field_enu_gauss(*p)[0:2]) for p in (HOME, sydney)]
    change_deg = math.degrees(wrap_pi(decl[1] - decl[0]))
    assert abs(change_deg) > 10.0  # else this test would show nothing
    truth = hover_truth(6.0, yaw_rad=math.radians(-60.0))
    stream = sensor_stream(truth, seed=10, home=sydney)
    k_fix = round(3.0e6 / IMU_DT_US)
    stream = [
        [s for s in samples if k >= k_fix or not isinstance(s, GpsSample)] for k, samples in enumerate(stream)
    ]

    def yaw_errors_deg(states: list[VehicleState]) -> list[float]:
        return [
            math.degrees(wrap_pi(quat_to_euler(s.q_enu_flu)[2] - quat_to_euler(t.q_enu_flu)[2]))
            for s, t in zip(states, truth, strict=True)
        ]

    auto = Estimator()
    err = yaw_errors_deg(run(auto, stream))
    # before the fix: the heading of the wrong reference; from the fix on: corrected at once
    assert abs(err[k_fix - 1] - change_deg) <= 2.0
    assert max(abs(e) for e in err[k_fix:]) <= 2.0
    assert auto.status().mag_rejected == 0
    assert auto.status().origin_set

    explicit = Estimator()
    explicit.set_origin(*sydney)
    err = yaw_errors_deg(run(explicit, stream))
    assert max(abs(e) for e in err[250:]) <= 2.0


def test_first_fix_becomes_origin(hover20: list[Truth]) -> None:
    est = Estimator()
    stream = sensor_stream(hover20, seed=4)
    states = run(est, stream)
    first_fix = next(s for samples in stream for s in samples if isinstance(s, GpsSample))
    st = est.status()
    assert st.origin_lla == (first_fix.lat_deg, first_fix.lon_deg, first_fix.alt_amsl_m)
    # the origin is the first fix (10 m up, with its noise): positions are relative to it
    offset = pymap3d.geodetic2enu(*st.origin_lla, *HOME)
    shifted = [dataclasses.replace(t, pos_enu_m=tuple(np.subtract(t.pos_enu_m, offset))) for t in hover20]
    assert errors(states, shifted).pos_rms_m <= 0.15


# --- (d) GPS outliers -------------------------------------------------------------------------------------


def _shift_gps(stream: list[list[Sample]], t0_s: float, t1_s: float, north_m: float) -> int:
    """Move the fixes stamped in [t0, t1) ``north_m`` north; return how many."""
    n = 0
    for samples in stream:
        for i, s in enumerate(samples):
            if isinstance(s, GpsSample) and t0_s * 1e6 <= s.timestamp_us < t1_s * 1e6:
                e, nn, u = pymap3d.geodetic2enu(s.lat_deg, s.lon_deg, s.alt_amsl_m, *HOME)
                lat, lon, alt = pymap3d.enu2geodetic(e, nn + north_m, u, *HOME)
                samples[i] = dataclasses.replace(
                    s, lat_deg=float(lat), lon_deg=float(lon), alt_amsl_m=float(alt)
                )
                n += 1
    return n


def test_gps_jump_rejected_and_counted(hover20: list[Truth]) -> None:
    stream = sensor_stream(hover20, seed=5)
    n_bad = _shift_gps(stream, 10.0, 11.0, 50.0)  # one second of fixes 50 m off
    assert n_bad == 10
    est = estimator_at_home()
    states = run(est, stream)
    st = est.status()
    assert st.gps_pos_rejected == n_bad
    assert st.gps_vel_rejected == 0
    assert st.gps_resets == 0
    err = errors(states, hover20)
    print(f"GPS outliers: {err}")
    assert err.pos_rms_m <= 0.15
    k0 = round(10.0e6 / IMU_DT_US)
    worst = max(math.dist(s.pos_enu_m, t.pos_enu_m) for s, t in zip(states[k0:], hover20[k0:], strict=True))
    assert worst < 0.3


def test_lasting_gps_jump_resets_position(hover20: list[Truth]) -> None:
    cfg = EstimatorConfig()
    stream = sensor_stream(hover20, seed=6)
    _shift_gps(stream, 8.0, 20.0, 50.0)  # from 8 s on, GPS says 50 m north
    est = estimator_at_home()
    states = run(est, stream)
    st = est.status()
    assert st.gps_resets == 1
    k_reset = round((8.0 + cfg.gps_reset_timeout_us * 1e-6) * 1e6 / IMU_DT_US) + GPS_EVERY
    assert states[k_reset - 2 * GPS_EVERY].pos_enu_m[1] == pytest.approx(hover20[0].pos_enu_m[1], abs=0.5)
    assert states[-1].pos_enu_m[1] == pytest.approx(50.0, abs=0.3)


# --- (e) NaN / Inf samples ----------------------------------------------------------------------------------


def test_non_finite_samples_rejected_and_counted(hover20: list[Truth]) -> None:
    nan, inf = math.nan, math.inf
    stream = sensor_stream(hover20, seed=7)
    bad = {ImuSample: 0, MagSample: 0, BaroSample: 0, GpsSample: 0}
    for k in range(500, len(stream), 250):  # from 2 s on, once a second each, NaN or Inf in turn
        x = nan if (k // 250) % 2 else inf
        for i, sample in enumerate(stream[k]):
            bad_sample: Sample
            if isinstance(sample, ImuSample):
                bad_sample = dataclasses.replace(sample, gyro_flu_rad_s=(0.0, x, 0.0))
            elif isinstance(sample, MagSample):
                bad_sample = dataclasses.replace(sample, field_flu_gauss=(x, 0.0, 0.0))
            elif isinstance(sample, BaroSample):
                bad_sample = dataclasses.replace(sample, pressure_hpa=x)
            elif (k // 500) % 2:  # GPS: NaN/Inf in the velocity or in the latitude
                bad_sample = dataclasses.replace(sample, vel_enu_m_s=(0.0, 0.0, x))
            else:
                bad_sample = dataclasses.replace(sample, lat_deg=x)
            stream[k][i] = bad_sample
            bad[type(bad_sample)] += 1
        # and a NaN accelerometer sample in between
        imu = stream[k + 100][0]
        assert isinstance(imu, ImuSample)
        stream[k + 100][0] = dataclasses.replace(imu, accel_flu_m_s2=(nan, 0.0, 9.8))
        bad[ImuSample] += 1
    est = estimator_at_home()
    states = run(est, stream)
    st = est.status()
    assert bad[GpsSample] > 0
    assert (st.imu_invalid, st.mag_invalid, st.baro_invalid, st.gps_invalid) == (
        bad[ImuSample],
        bad[MagSample],
        bad[BaroSample],
        bad[GpsSample],
    )
    for s in states:
        assert all(math.isfinite(v) for v in (*s.pos_enu_m, *s.vel_enu_m_s, *s.q_enu_flu, *s.rate_flu_rad_s))
    assert all(math.isfinite(v) for v in (*st.pos_std_enu_m, *st.att_std_rad, *st.gyro_bias_flu_rad_s))
    err = errors(states, hover20)
    assert err.pos_rms_m <= 0.15
    assert err.att_rms_deg <= 1.0


def test_non_advancing_imu_timestamp_refused(hover20: list[Truth]) -> None:
    est = estimator_at_home()
    stream = sensor_stream(hover20[:500], seed=8)
    run(est, stream)
    before = est.state()
    last_imu = stream[-1][0]
    assert isinstance(last_imu, ImuSample)
    est.on_imu(last_imu)  # the same timestamp again
    est.on_imu(dataclasses.replace(last_imu, timestamp_us=last_imu.timestamp_us - IMU_DT_US))
    assert est.state() == before
    assert est.status().imu_invalid == 2


# --- (f) determinism ---------------------------------------------------------------------------------------


def test_same_inputs_same_outputs(hover20: list[Truth]) -> None:
    stream = sensor_stream(hover20[:2500], seed=9)
    a, b = estimator_at_home(), estimator_at_home()
    states_a, states_b = run(a, stream), run(b, stream)
    assert states_a == states_b  # exact equality, not approximate
    assert a.status() == b.status()
    a.reset()
    assert not a.status().attitude_initialised
    assert a.status().origin_lla == HOME  # an explicit origin survives reset()
    assert run(a, stream) == states_a
    assert a.status() == b.status()


def test_deferred_filter_work_is_the_same_filter(hover20: list[Truth]) -> None:
    """The autopilot's order (GPS, ``propagate_imu``, read the state, ``run_filters``, magnetometer,
    baro) runs the same filter as ``on_imu`` then the rest: after each period the states agree
    exactly, and the state read before ``run_filters`` is the output propagated with that IMU sample."""
    stream = sensor_stream(hover20[:2500], seed=4, gps_delay_steps=3)
    # the datagram's order: a fix first, then HIL_SENSOR's IMU, magnetometer and baro
    stream = [sorted(samples, key=lambda s: not isinstance(s, GpsSample)) for samples in stream]
    reference = run(estimator_at_home(), stream)
    est = estimator_at_home()
    early: list[VehicleState] = []
    late: list[VehicleState] = []
    for samples in stream:
        imu = [s for s in samples if isinstance(s, ImuSample)]
        for s in samples:
            if isinstance(s, GpsSample):
                est.on_gps(s)
        est.propagate_imu(imu[0])
        early.append(est.state())
        est.run_filters()
        for s in samples:
            if isinstance(s, (MagSample, BaroSample)):
                feed(est, s)
        late.append(est.state())
    assert late == reference  # exact
    assert early[-1].timestamp_us == reference[-1].timestamp_us
    # the corrections reach the early read one period later: it differs, but by little
    differs = sum(e != r for e, r in zip(early, reference, strict=True))
    assert differs > 100
    gaps_m = [math.dist(e.pos_enu_m, r.pos_enu_m) for e, r in zip(early, reference, strict=True)]
    # one period's correction: up to 0.1 m while the filter converges, a few cm at most after 2 s
    # (against the 0.15 m RMS the estimate must hold), under 2 mm on average
    assert max(gaps_m) < 0.15
    assert max(gaps_m[500:]) < 0.05
    assert sum(gaps_m) / len(gaps_m) < 0.002


def test_an_input_runs_the_deferred_work_first(hover20: list[Truth]) -> None:
    """Feeding the next sample without ``run_filters`` does the deferred work first: driving the
    estimator with ``propagate_imu`` alone is the same as with ``on_imu``."""
    stream = sensor_stream(hover20[:1500], seed=5)
    reference = run(estimator_at_home(), stream)
    est = estimator_at_home()
    states = []
    for samples in stream:
        for s in samples:
            if isinstance(s, ImuSample):
                est.propagate_imu(s)
            else:
                feed(est, s)
        est.run_filters()
        states.append(est.state())
    assert states == reference


# --- (g) IMU-rate output, filter-rate prediction ---------------------------------------------------------


def test_state_follows_every_imu_sample(hover20: list[Truth]) -> None:
    """The filters predict once per filter interval, but the output moves with every IMU sample: its
    time, rate and attitude are those of the latest sample, and across a sample without any fusion it
    moves by that sample's integration only (rate and velocity times dt; no jump at filter updates)."""
    est = estimator_at_home()
    stream = sensor_stream(hover20[:1500], seed=13)
    run(est, stream[:1000])

    def fusions(st: EstimatorStatus) -> int:
        return st.accel_fused + st.mag_fused + st.tilt_aid_fused + st.gps_fused + st.baro_fused

    prev, quiet = est.state(), 0
    for samples in stream[1000:]:
        before = est.status()
        for s in samples:
            feed(est, s)
        st = est.state()
        imu = samples[0]
        assert isinstance(imu, ImuSample)
        assert st.timestamp_us == imu.timestamp_us
        rate = np.subtract(imu.gyro_flu_rad_s, before.gyro_bias_flu_rad_s)  # the bias it was corrected with
        assert st.rate_flu_rad_s == pytest.approx(rate, abs=1e-12)
        assert st.q_enu_flu != prev.q_enu_flu
        assert st.pos_enu_m != prev.pos_enu_m
        if fusions(est.status()) == fusions(before):
            quiet += 1
            dt_s = IMU_DT_US * 1e-6
            assert math.radians(attitude_error_deg(st.q_enu_flu, prev.q_enu_flu)) <= (
                math.hypot(*rate) * dt_s + 1e-7  # the acos in attitude_error_deg resolves ~1e-8 rad
            )
            speed = max(math.hypot(*st.vel_enu_m_s), math.hypot(*prev.vel_enu_m_s))
            assert math.dist(st.pos_enu_m, prev.pos_enu_m) <= speed * dt_s + 1e-3 * dt_s
        prev = st
    assert quiet > 300  # most samples fuse nothing (fusions every 40 ms, GPS at 10 Hz)


def _rotating(q: Quat, k: int) -> Quat:
    return quat_multiply(q, euler_to_quat(0.004 * k, -0.006 * k, 0.01 * k))


def test_one_filter_update_per_interval_matches_per_sample_updates() -> None:
    """Predicting the covariance (and the position state) once over ten IMU samples gives what ten
    per-sample predictions give, and it does not move the output."""
    cfg = EstimatorConfig()
    q0 = euler_to_quat(0.1, -0.2, 0.5)
    att_once, att_each = AttitudeMekf(cfg), AttitudeMekf(cfg)
    pos_once, pos_each = PositionKf(cfg), PositionKf(cfg)
    for att in (att_once, att_each):
        att.initialise(q0)
    for pos in (pos_once, pos_each):
        pos.initialise(0, (1.0, 2.0, 10.0), (0.5, -0.2, 0.1), 0.3, 0.3, 0.4)
    for k in range(1, 11):
        for att, pos in ((att_once, pos_once), (att_each, pos_each)):
            att.propagate((0.8, -0.5, 1.2), 0.004)
            pos.propagate(k * 4000, (0.5, -0.3, 9.9), _rotating(q0, k), 0.004)
        att_each.flush()
        pos_each.flush()
    q_out, p_out, v_out = att_once.q_enu_flu, pos_once.pos_enu_m, pos_once.vel_enu_m_s
    att_once.flush()
    pos_once.flush()
    assert att_once.q_enu_flu == pytest.approx(q_out, abs=1e-12)
    assert pos_once.pos_enu_m == pytest.approx(p_out, abs=1e-12)
    assert pos_once.vel_enu_m_s == pytest.approx(v_out, abs=1e-12)
    assert att_once.q_enu_flu == pytest.approx(att_each.q_enu_flu, abs=1e-12)
    assert pos_once.pos_enu_m == pytest.approx(pos_each.pos_enu_m, abs=1e-12)
    assert pos_once.history.latest == pytest.approx(pos_each.history.latest, abs=1e-12)
    assert att_once.attitude_std_rad() == pytest.approx(att_each.attitude_std_rad(), rel=1e-4)
    assert att_once.gyro_bias_std_rad_s() == pytest.approx(att_each.gyro_bias_std_rad_s(), rel=1e-6)
    assert pos_once.pos_std_enu_m() == pytest.approx(pos_each.pos_std_enu_m(), rel=1e-4)
    assert pos_once.vel_std_enu_m_s() == pytest.approx(pos_each.vel_std_enu_m_s(), rel=1e-4)


# --- smaller pieces -----------------------------------------------------------------------------------------


def test_status_is_frozen_and_reports_before_alignment() -> None:
    est = Estimator()
    st = est.status()
    assert isinstance(st, EstimatorStatus)
    assert not (st.attitude_initialised or st.position_initialised or st.origin_set)
    assert est.state() == VehicleState(timestamp_us=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.timestamp_us = 1  # type: ignore[misc]


def test_config_validated() -> None:
    with pytest.raises(ValueError, match="baro_noise_m"):
        EstimatorConfig(baro_noise_m=-1.0)
    with pytest.raises(ValueError, match="innovation_gate_sigma"):
        EstimatorConfig(innovation_gate_sigma=math.nan)
    with pytest.raises(ValueError, match="origin"):
        Estimator().set_origin(math.nan, 8.0, 400.0)


def test_delta_velocity_history_interpolates() -> None:
    h = DeltaVelocityHistory(span_us=100_000)
    h.clear(0)
    for k in range(1, 101):
        h.add(k * 4000, (0.004, 0.0, -0.004), (0.0, 0.0, 0.04))
    mid = h.at(398_000)  # halfway between two entries: 99.5 steps
    assert mid is not None
    assert mid[0] == pytest.approx(99.5 * 0.004)
    assert mid[5] == pytest.approx(99.5 * 0.04)
    assert h.at(500_000) == h.latest
    assert h.at(100_000) is None  # older than the span kept


def test_constructor_origin_is_the_set_origin_and_none_is_the_default(hover20: list[Truth]) -> None:
    """``Estimator(origin_lla=…)`` (the autopilot's ``--home``) flies the same filter as ``set_origin``
    right after construction; ``origin_lla=None`` is bit for bit the estimator without the argument."""
    stream = sensor_stream(hover20[:2500], seed=9)
    given, explicit = Estimator(origin_lla=HOME), estimator_at_home()
    assert given.status().origin_lla == HOME  # before any fix
    assert run(given, stream) == run(explicit, stream)
    assert given.status() == explicit.status()
    given.reset()
    assert given.status().origin_lla == HOME  # survives reset(), like set_origin
    default, none = Estimator(), Estimator(origin_lla=None)
    states = run(default, stream)
    assert run(none, stream) == states
    assert none.status() == default.status()
    assert default.status().origin_lla != HOME  # the first fix, not the home


@pytest.mark.parametrize("origin", [(90.5, 0.0, 0.0), (0.0, -180.5, 0.0), (0.0, 0.0, math.nan)])
def test_constructor_origin_out_of_range_is_refused(origin: tuple[float, float, float]) -> None:
    with pytest.raises(ValueError, match="invalid origin"):
        Estimator(origin_lla=origin)
