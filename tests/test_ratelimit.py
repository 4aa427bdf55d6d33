"""The token bucket, with an injected clock: bursts, refills, Retry-After, bounded memory."""

from __future__ import annotations

import pytest

from app.ratelimit import RateLimiter


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


def test_a_minutes_worth_then_the_steady_rate(clock: FakeClock) -> None:
    limiter = RateLimiter(clock=clock)
    decisions = [limiter.hit("key:1", 60) for _ in range(61)]
    assert all(d.allowed for d in decisions[:60])
    assert [d.remaining for d in decisions[:3]] == [59, 58, 57]
    refused = decisions[60]
    assert not refused.allowed
    assert refused.retry_after_s == 1
    assert refused.remaining == 0
    clock.now += 1.0
    assert limiter.hit("key:1", 60).allowed
    assert not limiter.hit("key:1", 60).allowed


def test_retry_after_is_whole_seconds_until_a_token(clock: FakeClock) -> None:
    limiter = RateLimiter(clock=clock)
    assert limiter.hit("k", 1).allowed
    assert limiter.hit("k", 1).retry_after_s == 60
    clock.now += 59.5
    assert limiter.hit("k", 1).retry_after_s == 1  # 0.5 s rounds up, never down to 0
    clock.now += 0.5
    assert limiter.hit("k", 1).allowed


def test_refused_requests_take_no_token(clock: FakeClock) -> None:
    limiter = RateLimiter(clock=clock)
    limiter.hit("k", 2)
    limiter.hit("k", 2)
    for _ in range(10):
        assert not limiter.hit("k", 2).allowed
    clock.now += 30.0
    assert limiter.hit("k", 2).allowed


def test_buckets_are_independent(clock: FakeClock) -> None:
    limiter = RateLimiter(clock=clock)
    assert limiter.hit("key:1", 1).allowed
    assert not limiter.hit("key:1", 1).allowed
    assert limiter.hit("key:2", 1).allowed
    assert limiter.hit("ip:203.0.113.7", 1).allowed


def test_a_changed_limit_applies_at_once(clock: FakeClock) -> None:
    limiter = RateLimiter(clock=clock)
    for _ in range(10):
        limiter.hit("k", 10)
    assert not limiter.hit("k", 10).allowed
    clock.now += 6.0  # one token at 10/min
    assert limiter.hit("k", 600).allowed  # refilled at the old rate, spent under the new one
    clock.now += 0.1  # one token at 600/min
    assert limiter.hit("k", 600).allowed


def test_idle_full_buckets_are_evicted(clock: FakeClock) -> None:
    limiter = RateLimiter(clock=clock)
    for i in range(100):
        limiter.hit(f"ip:{i}", 60)
    assert len(limiter) == 100
    clock.now += 1.5  # each took one token at 60/min: full again after 1 s
    limiter.hit("ip:new", 60)
    assert len(limiter) == 1


def test_memory_is_capped_least_recently_used_first(clock: FakeClock) -> None:
    limiter = RateLimiter(clock=clock, max_buckets=50)
    for i in range(1000):
        limiter.hit(f"ip:{i}", 1)
    assert len(limiter) == 50
    # The newest callers are still limited; the oldest were forgotten.
    assert not limiter.hit("ip:999", 1).allowed
    assert limiter.hit("ip:0", 1).allowed


def test_bad_arguments_are_refused(clock: FakeClock) -> None:
    with pytest.raises(ValueError, match="max_buckets"):
        RateLimiter(clock=clock, max_buckets=0)
    with pytest.raises(ValueError, match="per_minute"):
        RateLimiter(clock=clock).hit("k", 0)
