"""Only one trainer drives campaigns at a time; a released (or lapsed) lock passes to the next."""

from __future__ import annotations

import pytest
from redis import Redis

from services.trainer.lock import TrainerLock

pytestmark = pytest.mark.services


def test_second_trainer_stands_by_until_the_first_lets_go(redis_url):
    r = Redis.from_url(redis_url)
    first, second = TrainerLock(r, "lock-test", 30), TrainerLock(r, "lock-test", 30)
    try:
        assert first.hold() and first.hold()  # taking and renewing
        assert not second.hold()
        first.release()
        assert second.hold() and not first.hold()
        assert 0 < r.pttl(second.key) <= 30_000
    finally:
        second.release()
        r.close()


def test_unreachable_redis_does_not_stop_the_trainer():
    r = Redis(port=1, socket_connect_timeout=0.2)
    assert TrainerLock(r, "x", 5).hold()
