"""Fixtures: a real mosquitto broker per test (killed at teardown)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from sitl_stub.process import free_tcp_port
from tests.mqtt.broker import Broker


@pytest.fixture
def make_broker(tmp_path: Path) -> Iterator[Callable[..., Broker]]:
    """Brokers for this test (not started); all killed at teardown."""
    made: list[Broker] = []

    def make(
        *, users: dict[str, str] | None = None, port: int | None = None, tls: bool = False
    ) -> Broker:
        b = Broker(
            tmp_path / f"broker{len(made)}",
            port or free_tcp_port(),
            users or {},
            tls_port=free_tcp_port() if tls else None,
        )
        made.append(b)
        return b

    yield make
    for b in made:
        b.stop()


@pytest.fixture
def broker(make_broker: Callable[..., Broker]) -> Broker:
    """An anonymous broker, already running."""
    b = make_broker()
    b.start()
    return b
