from __future__ import annotations

from collections.abc import AsyncIterator

import pytest

from tests.link.fakes import Wire, open_wire


@pytest.fixture(params=["memory", "udp"])
async def wire(request: pytest.FixtureRequest) -> AsyncIterator[Wire]:
    """Each test that takes it runs twice: in memory, and over loopback UDP."""
    async with open_wire(request.param) as w:
        yield w
