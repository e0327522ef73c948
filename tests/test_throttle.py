"""The rate limiter counts items and refills at its rate; the throttled log writes a line
per key per interval and says how many it held back. A made-up clock, real logging."""

import logging

import pytest

from livedance.throttle import RateLimiter, ThrottledLog


def test_rate_limiter_counts_items_not_calls():
    now = [0.0]
    rl = RateLimiter(100, 200, clock=lambda: now[0])
    assert rl.take("a", 256) == 200  # one bundle of 256 spends the whole burst
    assert rl.take("a", 1) == 0
    assert rl.take("b", 5) == 5  # each sender has its own bucket
    now[0] += 0.5
    assert rl.available("a") == 50 and rl.take("a", 256) == 50
    now[0] += 100.0
    assert rl.available("a") == 200  # never more than the burst
    with pytest.raises(ValueError):
        RateLimiter(0, 10)


def test_rate_limiter_forgets_quiet_senders_past_its_bound():
    rl = RateLimiter(10, 10, max_keys=4)
    for k in range(100):
        rl.take(k, 1)
    assert len(rl._buckets) <= 4


def test_throttled_log_writes_once_an_interval_per_key_and_counts_the_rest(caplog):
    now = [0.0]
    log = ThrottledLog(logging.getLogger("t"), interval=1.0, clock=lambda: now[0])
    with caplog.at_level(logging.WARNING, "t"):
        for _ in range(62208):
            log("a", "no recorder configured")
        log("b", "other %d", 1)
        now[0] += 1.0
        log("a", "no recorder configured")
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [
        "no recorder configured",
        "other 1",
        "no recorder configured (and 62207 more like it since the last such line)",
    ]
    assert log.suppressed == 62207 and log.logged == 3
