"""One trainer at a time: a Redis key with a short TTL that the active trainer keeps renewing.

Two trainers would not corrupt anything (labels are unique, chunks idempotent) but would queue
the same work twice. A killed trainer's lock simply expires, so a replacement takes over after
at most ``ttl`` seconds. With Redis unreachable the trainer goes on unlocked: driving campaigns
from SQL matters more than the rare duplicate chunk.
"""

from __future__ import annotations

import uuid

from redis import Redis
from redis.exceptions import RedisError

# renew only if we still own it: compare-and-expire in one server-side step
_RENEW = (
    "if redis.call('get', KEYS[1]) == ARGV[1] then return redis.call('pexpire', KEYS[1], ARGV[2]) end "
    "return 0"
)


class TrainerLock:
    def __init__(self, redis: Redis, name: str, ttl: float) -> None:
        self.redis = redis
        self.key = f"prism:trainer:{name}"
        self.token = uuid.uuid4().hex
        self.ms = max(int(ttl * 1000), 1000)

    def hold(self) -> bool:
        """Take or renew the lock; False while another live trainer holds it."""
        try:
            if self.redis.set(self.key, self.token, nx=True, px=self.ms):
                return True
            return bool(self.redis.eval(_RENEW, 1, self.key, self.token, self.ms))
        except RedisError:
            return True

    def release(self) -> None:
        try:
            if self.redis.get(self.key) == self.token.encode():
                self.redis.delete(self.key)
        except RedisError:
            pass
