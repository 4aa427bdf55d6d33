"""A growing delay after repeated failed logins, per client address and per name.

After :data:`FREE_FAILURES` failures in a row for a key (a client address, or
an admin name), the key is locked for :data:`FIRST_DELAY_S`, doubling with each
further failure up to :data:`MAX_DELAY_S`. While locked, a login for that key
is answered 429 with ``Retry-After`` *without checking the password*, so
guessing runs at one try per delay whatever the guesser does. A login counts as
failed from the moment it passes the check (:meth:`LoginDelay.attempt`) until it
succeeds, so guesses sent at once are counted before any of them is answered. A success resets
both keys; a key forgotten after :data:`FORGET_AFTER_S` of quiet starts over.

The state lives in this process's memory, bounded to :data:`MAX_KEYS` keys
(least recently touched dropped first). Several server processes (issue 14)
each keep their own, so the guess rate is at most that many times higher; a
restart forgets it.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass

FREE_FAILURES = 5
FIRST_DELAY_S = 30.0
MAX_DELAY_S = 300.0
FORGET_AFTER_S = 3600.0
MAX_KEYS = 10_000


@dataclass
class _Failures:
    count: int
    last_at: float
    locked_until: float


class LoginDelay:
    """Failure counts per key; ``clock`` is seconds (monotonic), injectable for tests."""

    def __init__(
        self, clock: Callable[[], float] = time.monotonic, max_keys: int = MAX_KEYS
    ) -> None:
        self._clock = clock
        self._max_keys = max_keys
        self._keys: OrderedDict[str, _Failures] = OrderedDict()
        self._lock = threading.RLock()  # attempt() holds it around the others

    def retry_after(self, keys: Iterable[str]) -> float:
        """Seconds until a login for these keys may be tried (0: now)."""
        now = self._clock()
        with self._lock:
            waits = [f.locked_until - now for k in keys if (f := self._keys.get(k)) is not None]
        return max([0.0, *waits])

    def attempt(self, keys: Iterable[str]) -> float:
        """Begin a login: the seconds to wait if a key is locked (nothing counted), else 0
        with the attempt already counted as failed (:meth:`succeeded` forgets it).

        Checking and counting are one step under the lock, so logins sent at once cannot
        all pass the check while the first of them is still hashing its password.
        """
        keys = tuple(keys)
        with self._lock:
            wait = self.retry_after(keys)
            if wait <= 0:
                self.failed(keys)
        return wait

    def failed(self, keys: Iterable[str]) -> None:
        """Count a failed login for each key; lock it once it is past the free failures."""
        now = self._clock()
        with self._lock:
            for key in keys:
                entry = self._keys.pop(key, None)
                if entry is None or now - entry.last_at > FORGET_AFTER_S:
                    entry = _Failures(0, now, now)
                entry.count += 1
                entry.last_at = now
                if entry.count >= FREE_FAILURES:
                    delay = FIRST_DELAY_S * 2 ** min(entry.count - FREE_FAILURES, 16)
                    entry.locked_until = now + min(delay, MAX_DELAY_S)
                self._keys[key] = entry
            while len(self._keys) > self._max_keys:
                self._keys.popitem(last=False)

    def succeeded(self, keys: Iterable[str]) -> None:
        """Forget the failures of these keys."""
        with self._lock:
            for key in keys:
                self._keys.pop(key, None)

    def __len__(self) -> int:
        return len(self._keys)
