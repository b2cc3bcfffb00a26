"""State estimation: attitude MEKF + loosely coupled position/velocity Kalman filter, on filterpy.

* :mod:`~autopilot.estimation.attitude`: multiplicative EKF (error state in a filterpy
  ``KalmanFilter``) for ``q_enu_flu`` and gyro bias; gravity-direction, magnetic-heading and
  GPS-velocity tilt-aiding updates, on the state and gyro propagation of
  :mod:`~autopilot.estimation.attitude_core`.
* :mod:`~autopilot.estimation.position`: linear filterpy ``KalmanFilter`` for position and velocity
  (ENU), accelerometer bias along body z and baro offset; GPS position/velocity and baro updates.
* :mod:`~autopilot.estimation.estimator`: :class:`Estimator`, the sensor-callback front end, on
  :mod:`~autopilot.estimation.fusion` (the gated measurement updates and their re-alignments).
* :mod:`~autopilot.estimation.config`: :class:`EstimatorConfig`, every tuning constant.

Pure: no I/O, no clock, no asyncio; time is the samples' ``timestamp_us``. The default tuning is
designed for the SITL plant's default sensors: accelerometer 2.0e-3 m/s²/√Hz white noise and
3e-4 m/s³/√Hz bias walk; gyro 1.8e-4 rad/s/√Hz and 2e-5 rad/s²/√Hz; magnetometer 0.002 gauss per
axis; baro 0.012 hPa (≈ 0.1 m); GPS at 10 Hz with 0.1 m horizontal, 0.2 m vertical and 0.03 m/s
velocity σ.
"""

from autopilot.estimation.config import EstimatorConfig
from autopilot.estimation.estimator import Estimator
from autopilot.estimation.status import EstimatorStatus

__all__ = ["Estimator", "EstimatorConfig", "EstimatorStatus"]
