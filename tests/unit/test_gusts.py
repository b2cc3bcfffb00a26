"""Gusts (sitl.gusts): the statistics the model promises, its determinism, and the plant's wind input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.airframe import Frame, load_builtin_vehicle
from sitl.closed_loop import with_wind
from sitl.dynamics import Plant
from sitl.gusts import GustModel


def _samples(model: GustModel, n: int, dt_us: int) -> np.ndarray:
    return np.array([model.wind_enu_m_s(k * dt_us) for k in range(n)])


def test_gusts_have_the_sigma_and_correlation_time_asked_for() -> None:
    model = GustModel((3.0, -1.0, 0.0), 1.5, tau_s=2.0, seed=7)
    w = _samples(model, 200_000, 20_000)  # 4 000 s at 50 Hz: 2 000 correlation times
    g = w - np.array([3.0, -1.0, 0.0])
    assert np.abs(g.mean(axis=0)).max() < 0.1  # about the mean wind
    np.testing.assert_allclose(g.std(axis=0), [1.5, 1.5, 0.75], rtol=0.06)  # vertical half
    lag = 100  # 2 s = tau: correlation e^-1
    r = np.mean(g[:-lag, 0] * g[lag:, 0]) / g[:, 0].var()
    assert abs(r - math.exp(-1.0)) < 0.06, r


def test_the_same_seed_gives_the_same_gusts_and_another_seed_others() -> None:
    a = _samples(GustModel((0.0, 0.0, 0.0), 1.0, seed=3), 500, 4000)
    b = _samples(GustModel((0.0, 0.0, 0.0), 1.0, seed=3), 500, 4000)
    c = _samples(GustModel((0.0, 0.0, 0.0), 1.0, seed=4), 500, 4000)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_a_repeated_time_gives_the_same_wind_and_zero_sigma_the_mean() -> None:
    model = GustModel((1.0, 2.0, 0.5), 0.8, seed=1)
    first = model.wind_enu_m_s(4000)
    assert model.wind_enu_m_s(4000) == first
    calm = GustModel((1.0, 2.0, 0.5), 0.0)
    assert {calm.wind_enu_m_s(k * 4000) for k in range(50)} == {(1.0, 2.0, 0.5)}


@pytest.mark.parametrize(
    ("args", "message"),
    [(((0.0, 0.0, 0.0), -1.0), "sigma"), (((0.0, 0.0, 0.0), math.nan), "sigma"),
     (((math.inf, 0.0, 0.0), 1.0), "mean wind")],
)  # fmt: skip
def test_bad_gust_settings_are_refused(args: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GustModel(*args)
    with pytest.raises(ValueError, match="correlation time"):
        GustModel((0.0, 0.0, 0.0), 1.0, tau_s=0.0)


def test_the_plant_flies_in_the_wind_it_is_given_each_step() -> None:
    vehicle = with_wind(load_builtin_vehicle(Frame.X), (0.0, 0.0, 0.0))
    plant = Plant(vehicle)
    still = plant.initial_state(pos_enu_m=(0.0, 0.0, 10.0))
    before = plant.advance(still, (0.0,) * 4, 0.5).vel_enu_m_s
    plant.set_wind((5.0, 0.0, 0.0))
    after = plant.advance(still, (0.0,) * 4, 0.5).vel_enu_m_s
    assert before[0] == 0.0 and after[0] > 0.05  # dragged downwind, east
    with pytest.raises(ValueError, match="finite"):
        plant.set_wind((math.nan, 0.0, 0.0))
