"""Homes anywhere on Earth: ``--home`` in both spellings, ``PX4_HOME_*``, ranges and one-line errors.

The parsers are the real ones of ``sitl plant``, ``sitl run``, ``sitl demo`` and ``autopilot``; the
processes themselves fly these homes in ``tests/sitl/test_homes.py``.
"""

from __future__ import annotations

import pytest

from autopilot import cli as autopilot_cli
from autopilot.home import (
    HomeError,
    format_home,
    home_from_env,
    join_home_values,
    parse_home,
    resolve_home,
)
from sitl import cli as sitl_cli
from sitl.runner import error_line

QUADRANTS = {
    "NE Zurich": (47.397742, 8.545594, 488.0),
    "SE Sydney": (-33.87, 151.21, 40.0),
    "SW Santiago": (-33.45, -70.67, 570.0),
    "NW Seattle": (47.61, -122.33, 50.0),
    "North Pole": (90.0, 0.0, 0.0),
    "South Pole": (-90.0, 180.0, 2835.0),
}
ENV = ("PX4_HOME_LAT", "PX4_HOME_LON", "PX4_HOME_ALT")


def spelled(home: tuple[float, float, float]) -> str:
    return ",".join(repr(v) for v in home)


@pytest.mark.parametrize("home", QUADRANTS.values(), ids=QUADRANTS.keys())
def test_parse_home_takes_every_home_on_earth(home: tuple[float, float, float]) -> None:
    assert parse_home(spelled(home)) == home
    assert parse_home(format_home(home)) == home  # what sitl run hands its children, exactly


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("90.0001,0,0", "latitude 90.0001 is outside -90..90"),
        ("-91,0,0", "latitude -91 is outside -90..90"),
        ("0,180.5,0", "longitude 180.5 is outside -180..180"),
        ("0,-181,0", "longitude -181 is outside -180..180"),
        ("nan,0,0", "latitude nan is outside"),
        ("0,inf,0", "longitude inf is outside"),
        ("0,0,nan", "altitude nan is not a finite number"),
        ("0,0,-inf", "altitude -inf is not a finite number"),
        ("1,2", "expected LAT,LON,ALT"),
        ("1,2,3,4", "expected LAT,LON,ALT"),
        ("", "expected LAT,LON,ALT"),
        ("-33.87;151.21;40", "expected LAT,LON,ALT"),
        ("south,151.21,40", "must be numbers"),
        ("-33.87,151.21,", "must be numbers"),
    ],
)
def test_bad_homes_get_one_line_naming_the_problem(text: str, message: str) -> None:
    with pytest.raises(HomeError, match=message) as info:
        parse_home(text)
    assert "\n" not in str(info.value)
    assert repr(text) in str(info.value)  # the value as the user typed it


def test_environment_all_three_or_none() -> None:
    assert home_from_env({}) is None
    assert home_from_env(dict.fromkeys(ENV, "")) is None  # empty is unset, as in a shell
    assert home_from_env(dict(zip(ENV, ("-33.87", " 151.21 ", "40"), strict=True))) == (-33.87, 151.21, 40.0)
    with pytest.raises(HomeError, match="PX4_HOME_LAT, PX4_HOME_LON set without PX4_HOME_ALT"):
        home_from_env({"PX4_HOME_LAT": "-33.87", "PX4_HOME_LON": "151.21"})
    with pytest.raises(HomeError, match="PX4_HOME_ALT set without PX4_HOME_LAT, PX4_HOME_LON"):
        home_from_env({"PX4_HOME_ALT": "40"})
    with pytest.raises(HomeError, match="PX4_HOME_LON='east' is not a number"):
        home_from_env(dict(zip(ENV, ("-33.87", "east", "40"), strict=True)))
    with pytest.raises(HomeError, match=r"PX4_HOME_LAT/LON/ALT: latitude 133\.87 is outside"):
        home_from_env(dict(zip(ENV, ("133.87", "151.21", "40"), strict=True)))


def test_the_flag_wins_over_the_environment() -> None:
    env = dict(zip(ENV, ("-33.87", "151.21", "40"), strict=True))
    assert resolve_home("47.61,-122.33,50", env) == (47.61, -122.33, 50.0)
    assert resolve_home(None, env) == (-33.87, 151.21, 40.0)
    assert resolve_home(None, {}) is None
    # with a flag the environment is not read at all, so a broken one does not matter
    assert resolve_home("1,2,3", {"PX4_HOME_LAT": "junk"}) == (1.0, 2.0, 3.0)


def test_join_home_values_only_joins_a_negative_home() -> None:
    assert join_home_values(["run", "--home", "-33.87,151.21,40", "--seed", "-1"]) == [
        "run",
        "--home=-33.87,151.21,40",
        "--seed",
        "-1",
    ]
    assert join_home_values(["--home", "-.5,-1,0"]) == ["--home=-.5,-1,0"]
    unchanged = [
        ["--home", "33.87,151.21,40"],  # argparse reads it as it is
        ["--home=-33.87,151.21,40"],
        ["--home", "--frame", "x"],  # a missing value stays an argparse error
        ["--home"],
        ["--", "--home", "-1,2,3"],
        ["--autopilot-arg", "-33,1,1"],
    ]
    for argv in unchanged:
        assert join_home_values(argv) == argv


SPELLINGS = {
    "one word": lambda home: [f"--home={home}"],
    "two words": lambda home: ["--home", home],
}


@pytest.mark.parametrize("spelling", SPELLINGS.values(), ids=SPELLINGS.keys())
@pytest.mark.parametrize("home", QUADRANTS.values(), ids=QUADRANTS.keys())
@pytest.mark.parametrize("command", ["plant", "run", "demo"])
def test_sitl_parsers_take_both_spellings(
    command: str, home: tuple[float, float, float], spelling: object
) -> None:
    words = spelling(spelled(home))  # type: ignore[operator]
    args = sitl_cli.build_parser().parse_args(join_home_values([command, *words]))
    assert parse_home(args.home) == home


@pytest.mark.parametrize("spelling", SPELLINGS.values(), ids=SPELLINGS.keys())
@pytest.mark.parametrize("home", QUADRANTS.values(), ids=QUADRANTS.keys())
def test_autopilot_home_is_the_estimator_origin(home: tuple[float, float, float], spelling: object) -> None:
    words = spelling(spelled(home))  # type: ignore[operator]
    args = autopilot_cli.build_parser().parse_args(join_home_values(words))
    assert autopilot_cli.config_from_args(args, environ={}).origin_lla == home


def test_autopilot_origin_from_the_environment_or_none() -> None:
    parser = autopilot_cli.build_parser()
    env = dict(zip(ENV, ("-34.6", "-58.38", "25"), strict=True))
    assert autopilot_cli.config_from_args(parser.parse_args([]), environ=env).origin_lla == (
        -34.6,
        -58.38,
        25.0,
    )
    assert autopilot_cli.config_from_args(parser.parse_args([]), environ={}).origin_lla is None
    flagged = parser.parse_args(["--home=1,2,3"])
    assert autopilot_cli.config_from_args(flagged, environ=env).origin_lla == (1.0, 2.0, 3.0)
    with pytest.raises(autopilot_cli.CliError, match="PX4_HOME_LAT set without"):
        autopilot_cli.config_from_args(parser.parse_args([]), environ={"PX4_HOME_LAT": "1"})


def test_main_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert autopilot_cli.main(["--home", "-33.87,951.21,40"]) == 2
    err = capsys.readouterr().err
    assert (
        err == "autopilot: error: --home '-33.87,951.21,40': longitude 951.21 is outside -180..180 degrees\n"
    )
    assert sitl_cli.main(["plant", "--home", "-133.87,151.21,40"]) == 2
    err = capsys.readouterr().err
    assert err == "sitl: error: --home '-133.87,151.21,40': latitude -133.87 is outside -90..90 degrees\n"


def test_error_line_is_the_childs_last_line_without_its_prefix() -> None:
    usage = "usage: sitl plant [-h] ...\nsitl plant: error: argument --home: expected one argument\n"
    assert error_line(usage) == "argument --home: expected one argument"
    assert (
        error_line("autopilot: INFO x\nautopilot: error: gcs link cannot bind\n\n") == "gcs link cannot bind"
    )
    assert (
        error_line('Traceback (most recent call last):\n  File "x"\nValueError: bad\n') == "ValueError: bad"
    )
    assert error_line("") == "no output"
