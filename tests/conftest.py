"""End-to-end fixtures: a real ``graspd serve`` process on free loopback ports."""

from collections.abc import Iterator

import pytest

from graspd import Client
from graspd.process import ServerProcess


@pytest.fixture(scope="session")
def server() -> Iterator[ServerProcess]:
    """One shared server with the default configuration."""
    with ServerProcess() as process:
        yield process


@pytest.fixture
def client(server: ServerProcess) -> Iterator[Client]:
    with server.client(max_message_bytes=128 * 1024 * 1024) as c:
        yield c
