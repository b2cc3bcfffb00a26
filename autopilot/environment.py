"""Models of the world shared by the plant's sensors and the autopilot's estimator.

* The International Standard Atmosphere troposphere (pressure ↔ altitude, temperature).
* The Earth's magnetic field as the first-degree (tilted dipole) term of IGRF-14 at epoch 2025.0.
  A dipole gets the field strength and inclination right to a few percent and degrees; its
  declination can be off by ten degrees or more. The plant measures and the estimator expects the
  same model, so SITL is self-consistent; it is not a navigation-grade field model.

Frames: field vectors are ENU (x East, y North, z Up) in gauss.
"""

from __future__ import annotations

import math

from autopilot.rotation import Vec3

SEA_LEVEL_PRESSURE_HPA = 1013.25
SEA_LEVEL_TEMPERATURE_K = 288.15
TEMPERATURE_LAPSE_K_M = 0.0065
_GAS_CONSTANT_J_KG_K = 287.05287
_G0 = 9.80665
_ISA_EXPONENT = _G0 / (_GAS_CONSTANT_J_KG_K * TEMPERATURE_LAPSE_K_M)  # ≈ 5.25588

# IGRF-14, epoch 2025.0, degree 1 (nT)
_IGRF_G10_NT = -29350.0
_IGRF_G11_NT = -1410.3
_IGRF_H11_NT = 4545.5
_EARTH_REFERENCE_RADIUS_M = 6371200.0
_NT_PER_GAUSS = 1.0e5


def isa_temperature_k(alt_amsl_m: float) -> float:
    """ISA troposphere temperature [K] at ``alt_amsl_m`` [m]."""
    return SEA_LEVEL_TEMPERATURE_K - TEMPERATURE_LAPSE_K_M * alt_amsl_m


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """ISA troposphere static pressure [hPa] at altitude ``alt_amsl_m`` [m, AMSL].

    Self-contained (the temperature of :func:`isa_temperature_k` written in): the SITL sensor kernel
    compiles this very function with numba, which cannot call an uncompiled one.
    """
    temperature_k = SEA_LEVEL_TEMPERATURE_K - TEMPERATURE_LAPSE_K_M * alt_amsl_m
    return float(SEA_LEVEL_PRESSURE_HPA * (temperature_k / SEA_LEVEL_TEMPERATURE_K) ** _ISA_EXPONENT)


def isa_altitude_m(pressure_hpa: float) -> float:
    """Inverse of :func:`isa_pressure_hpa`: pressure altitude [m, AMSL] of ``pressure_hpa`` [hPa]."""
    if not pressure_hpa > 0.0:
        raise ValueError(f"pressure must be > 0 hPa, got {pressure_hpa}")
    ratio = float((pressure_hpa / SEA_LEVEL_PRESSURE_HPA) ** (1.0 / _ISA_EXPONENT))
    return (SEA_LEVEL_TEMPERATURE_K / TEMPERATURE_LAPSE_K_M) * (1.0 - ratio)


def earth_field_enu_gauss(lat_deg: float, lon_deg: float, alt_amsl_m: float = 0.0) -> Vec3:
    """Tilted-dipole geomagnetic field at a place [gauss, ENU].

    From the degree-1 potential ``V = a (a/r)² [g10 cosθ + (g11 cosλ + h11 sinλ) sinθ]`` with θ the
    (spherical) colatitude: ``X_north = (a/r)³ [−g10 sinθ + (g11 cosλ + h11 sinλ) cosθ]``,
    ``Y_east = (a/r)³ [g11 sinλ − h11 cosλ]``, ``Z_down = −2 (a/r)³ [g10 cosθ + (g11 cosλ + h11 sinλ) sinθ]``.
    """
    theta = math.radians(90.0 - lat_deg)
    lam = math.radians(lon_deg)
    ratio3 = (_EARTH_REFERENCE_RADIUS_M / (_EARTH_REFERENCE_RADIUS_M + alt_amsl_m)) ** 3
    ct, st = math.cos(theta), math.sin(theta)
    horizontal = _IGRF_G11_NT * math.cos(lam) + _IGRF_H11_NT * math.sin(lam)
    north = ratio3 * (-_IGRF_G10_NT * st + horizontal * ct)
    east = ratio3 * (_IGRF_G11_NT * math.sin(lam) - _IGRF_H11_NT * math.cos(lam))
    down = -2.0 * ratio3 * (_IGRF_G10_NT * ct + horizontal * st)
    return (east / _NT_PER_GAUSS, north / _NT_PER_GAUSS, -down / _NT_PER_GAUSS)
