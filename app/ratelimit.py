"""Token-bucket rate limits, one bucket per API key or per client address.

A bucket holds up to ``per_minute`` tokens and refills at ``per_minute / 60``
tokens a second; a request takes one token, and is refused when there is none,
with the whole seconds until there will be one (``Retry-After``). So a caller
may burst up to a minute's worth and then goes at the steady rate.

State is in this process only. With N server processes (``planit serve
--workers N``, or N containers) each has its own buckets, and a caller spread
over them gets up to N times its limit; a shared store is issue 14's business
(load and security hardening). Memory is bounded: a bucket that has refilled
completely is indistinguishable from a new one and is dropped, and beyond
``max_buckets`` the least recently used bucket is dropped too (which at worst
gives that caller a fresh bucket).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

#: Buckets kept at most (one per active key or client address).
DEFAULT_MAX_BUCKETS = 10_000
#: Refill arithmetic is in floats; a token short by less than this is a whole token.
_EPSILON = 1e-9


@dataclass
class _Bucket:
    tokens: float
    per_minute: int
    updated: float

    @property
    def seconds_to_full(self) -> float:
        return (self.per_minute - self.tokens) * 60.0 / self.per_minute


@dataclass(frozen=True)
class Decision:
    """The answer for one request: allowed, or refused for ``retry_after_s`` seconds."""

    allowed: bool
    limit_per_minute: int
    remaining: int
    retry_after_s: int


class RateLimiter:
    """Token buckets keyed by a string (``key:12``, ``ip:203.0.113.7``).

    ``clock`` returns seconds on a monotonic scale (injected by tests). Safe to
    call from several threads.
    """

    def __init__(
        self,
        *,
        clock: Callable[[], float] = time.monotonic,
        max_buckets: int = DEFAULT_MAX_BUCKETS,
    ) -> None:
        if max_buckets < 1:
            raise ValueError("max_buckets must be at least 1")
        self._clock = clock
        self._max_buckets = max_buckets
        self._buckets: OrderedDict[str, _Bucket] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._buckets)

    def hit(self, key: str, per_minute: int) -> Decision:
        """Take one token from ``key``'s bucket of ``per_minute`` capacity, if there is one.

        A changed ``per_minute`` (the key's limit was edited) applies at once,
        keeping the tokens the caller has, capped at the new capacity.
        """
        if per_minute < 1:
            raise ValueError("per_minute must be at least 1")
        with self._lock:
            now = self._clock()
            self._evict_full(now)
            bucket = self._buckets.pop(key, None)
            if bucket is None:
                bucket = _Bucket(tokens=float(per_minute), per_minute=per_minute, updated=now)
            else:
                elapsed = max(0.0, now - bucket.updated)
                bucket.tokens = min(
                    float(per_minute), bucket.tokens + elapsed * bucket.per_minute / 60.0
                )
                bucket.per_minute = per_minute
                bucket.updated = now
            self._buckets[key] = bucket  # most recently used last
            while len(self._buckets) > self._max_buckets:
                self._buckets.popitem(last=False)
            if bucket.tokens >= 1.0 - _EPSILON:
                bucket.tokens = max(0.0, bucket.tokens - 1.0)
                return Decision(True, per_minute, math.floor(bucket.tokens + _EPSILON), 0)
            wait = (1.0 - bucket.tokens) * 60.0 / per_minute
            return Decision(False, per_minute, 0, max(1, math.ceil(wait - _EPSILON)))

    def _evict_full(self, now: float) -> None:
        # Oldest first: once one is not yet full, the younger ones are not either
        # (all refill at their own rate, so this is a heuristic stop, not a proof;
        # a bucket left behind is dropped on a later call or by the LRU cap).
        while self._buckets:
            key, oldest = next(iter(self._buckets.items()))
            if now - oldest.updated < oldest.seconds_to_full:
                return
            del self._buckets[key]
