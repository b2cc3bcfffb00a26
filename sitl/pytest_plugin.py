"""pytest plugin (entry point ``pytest11``: installed with the package): SITL vehicles as fixtures.

``sitl_vehicle`` is a factory: each call starts a plant and an autopilot (:func:`sitl.testing.start_vehicle`)
on free ports, with the logs in the test's own folder, and returns a :class:`sitl.testing.SitlVehicle`::

    async def test_takeoff(sitl_vehicle):
        v = sitl_vehicle(frame="x", params={"MIS_TAKEOFF_ALT": 5.0})
        drone = System()
        await drone.connect(system_address=v.mavsdk_url)
        ...
        v.wait_until(lambda: v.truth.pos_enu_m[2] > 4.5, timeout_sim_s=30)

At teardown every vehicle the test started is stopped. The logs of a test that failed are kept and
their folders are printed in its report ("sitl logs"); a passing test's are removed, unless
``--sitl-keep-logs`` is given.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Generator, Iterator
from pathlib import Path
from typing import Any

import pytest

from sitl.testing import SitlVehicle, VehicleSpec, start_vehicle

_STARTED = pytest.StashKey[list[SitlVehicle]]()
_FAILED = pytest.StashKey[bool]()


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("sitl", "SITL vehicles (sitl.pytest_plugin)")
    group.addoption("--sitl-keep-logs", action="store_true", help="keep the SITL logs of passing tests too")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item) -> Generator[None, Any, None]:
    outcome = yield
    report: pytest.TestReport = outcome.get_result()
    if report.failed:
        item.stash[_FAILED] = True
        vehicles = item.stash.get(_STARTED, [])
        if vehicles:
            report.sections.append(("sitl logs", "\n".join(str(v.log_dir) for v in vehicles)))


@pytest.fixture
def sitl_vehicle(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Callable[..., SitlVehicle]]:
    """Factory of SITL vehicles: keyword arguments are :class:`sitl.testing.VehicleSpec`'s fields
    (frame, vehicle, home, params, seed, speed_factor, faults, noise, noise_scale, wind_enu_m_s,
    gust_m_s, cpu, script, trajectory, plant_args, autopilot_args)."""
    started: list[SitlVehicle] = []
    request.node.stash[_STARTED] = started

    def make(**spec: Any) -> SitlVehicle:
        vehicle = start_vehicle(VehicleSpec(**spec), tmp_path / f"sitl-{len(started)}")
        started.append(vehicle)
        return vehicle

    yield make
    for vehicle in started:
        vehicle.stop()
    failed = request.node.stash.get(_FAILED, False)
    if not failed and not request.config.getoption("--sitl-keep-logs"):
        for vehicle in started:
            shutil.rmtree(vehicle.log_dir, ignore_errors=True)
