"""The STATUSTEXT token bucket (autopilot.mavlink.ratelimit) on an injected clock."""

from __future__ import annotations

import pytest

from autopilot.mavlink.ratelimit import TokenBucket


def test_burst_then_the_sustained_rate() -> None:
    bucket = TokenBucket(10.0, 100)
    # 1000 requests a second for 5 s: the burst of 100, then 10 a second
    allowed = sum(bucket.allow(k / 1000) for k in range(5000))
    assert 100 + 49 <= allowed <= 100 + 50
    # each further second of the flood lets exactly 10 more through
    more = sum(bucket.allow(5.0 + k / 1000) for k in range(1000))
    assert 9 <= more <= 10


def test_a_quiet_spell_refills_but_never_beyond_the_burst() -> None:
    bucket = TokenBucket(10.0, 3)
    assert [bucket.allow(0.0) for _ in range(4)] == [True, True, True, False]
    assert [bucket.allow(100.0) for _ in range(4)] == [True, True, True, False]


def test_a_clock_going_back_takes_nothing_and_gives_nothing() -> None:
    bucket = TokenBucket(10.0, 1)
    assert bucket.allow(10.0)
    assert not bucket.allow(5.0)
    assert not bucket.allow(10.05)  # half a token since 5.0
    assert bucket.allow(10.2)


@pytest.mark.parametrize(("rate", "burst"), [(0.0, 1), (-1.0, 1), (10.0, 0)])
def test_bad_configuration_is_refused(rate: float, burst: int) -> None:
    with pytest.raises(ValueError, match="rate_per_s"):
        TokenBucket(rate, burst)
