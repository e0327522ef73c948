"""The two throttles every input a sender controls goes through: a rate limiter that counts
items (OSC messages, not datagrams: a 256-message bundle is 256), and a throttled log for
every warning that can repeat (a flood of bad controls writes a line a second, saying how
many it stood for, never a line per packet)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Hashable
from typing import Any


class RateLimiter:
    """A token bucket per key (a sender's address): `rate` items a second on average and
    `burst` at once. `take(key, n)` says how many of `n` items may pass now (0..n) and
    spends that many. At most `max_keys` keys are kept: a flood of senders forgets the
    quiet ones (each starts again with a full bucket)."""

    def __init__(
        self,
        rate: float,
        burst: float,
        max_keys: int = 1024,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (rate > 0 and burst >= 1):
            raise ValueError(f"rate {rate!r} must be > 0 and burst {burst!r} >= 1")
        self.rate, self.burst, self.max_keys = float(rate), float(burst), int(max_keys)
        self.clock = clock
        self._buckets: dict[Hashable, list[float]] = {}

    def _bucket(self, key: Hashable) -> list[float]:
        now = self.clock()
        b = self._buckets.get(key)
        if b is None:
            if len(self._buckets) >= self.max_keys:
                self._buckets.clear()
            b = self._buckets[key] = [self.burst, now]
        b[0] = min(self.burst, b[0] + max(0.0, now - b[1]) * self.rate)
        b[1] = now
        return b

    def available(self, key: Hashable) -> int:
        """Whole items `key` may send now (nothing spent)."""
        return int(self._bucket(key)[0])

    def take(self, key: Hashable, n: int = 1) -> int:
        b = self._bucket(key)
        k = max(0, min(int(n), int(b[0])))
        b[0] -= k
        return k


class ThrottledLog:
    """A warning that may repeat, logged at most once per `interval` seconds per key; the
    next line says how many were held back meanwhile. Keys are the caller's (a category,
    an action's name); at most `max_keys` are remembered."""

    def __init__(
        self,
        logger: logging.Logger,
        interval: float = 1.0,
        level: int = logging.WARNING,
        max_keys: int = 256,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.logger, self.interval, self.level = logger, float(interval), level
        self.max_keys = max_keys
        self.clock = clock
        self._seen: dict[Hashable, list[float]] = {}  # key -> [last logged at, held back]
        self.logged = 0
        self.suppressed = 0

    def __call__(self, key: Hashable, msg: str, *args: Any, exc_info: bool = False) -> bool:
        """Log `msg % args` unless `key` was logged less than `interval` ago; True if it
        was written."""
        now = self.clock()
        s = self._seen.get(key)
        if s is not None and now - s[0] < self.interval:
            s[1] += 1
            self.suppressed += 1
            return False
        if s is None and len(self._seen) >= self.max_keys:
            self._seen.clear()
        held = int(s[1]) if s is not None else 0
        self._seen[key] = [now, 0]
        if held:
            msg += " (and %d more like it since the last such line)"
            args = (*args, held)
        self.logger.log(self.level, msg, *args, exc_info=exc_info)
        self.logged += 1
        return True
