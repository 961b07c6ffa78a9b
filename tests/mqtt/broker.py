"""A real mosquitto broker on a free loopback port, a subscriber to watch it, bridge helpers."""

from __future__ import annotations

import asyncio
import contextlib
import json
import shutil
import socket
import subprocess
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import aiomqtt

from bee_gcs.geo import Origin
from bee_gcs.mission import Grid
from bee_gcs.mqtt import MqttBridge, MqttParams

MOSQUITTO = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
MOSQUITTO_PASSWD = shutil.which("mosquitto_passwd") or "/usr/bin/mosquitto_passwd"
GRID = Grid(100, 100, 10.0)
ORIGIN = Origin()
MISSION = "test-mission"
# Fast reconnects so a test sees several attempts quickly.
FAST = MqttParams(backoff_initial_s=0.05, backoff_max_s=0.2, operation_timeout_s=2.0)
_READY_S = 10.0


def tls_files(directory: Path) -> tuple[Path, Path, Path]:
    """A throw-away CA and a server certificate for 127.0.0.1 and localhost (openssl)."""
    ca, ca_key = directory / "ca.pem", directory / "ca.key"
    cert, key, csr = directory / "server.pem", directory / "server.key", directory / "server.csr"
    ext = directory / "san.ext"
    ext.write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    for args in (
        ["req", "-x509", *ec, "-keyout", ca_key, "-out", ca, "-days", "1", "-subj", "/CN=test-ca"],
        ["req", *ec, "-keyout", key, "-out", csr, "-subj", "/CN=localhost"],
        [
            "x509",
            "-req",
            "-in",
            csr,
            "-CA",
            ca,
            "-CAkey",
            ca_key,
            "-CAcreateserial",
            "-out",
            cert,
            "-days",
            "1",
            "-extfile",
            ext,
        ],
    ):
        subprocess.run(["openssl", *map(str, args)], check=True, capture_output=True)
    return ca, cert, key


@dataclass
class Broker:
    """mosquitto on 127.0.0.1:port from a generated config; stop/start keep the port."""

    directory: Path
    port: int
    users: dict[str, str] = field(default_factory=dict)
    tls_port: int | None = None  # a second listener with TLS (certificates from tls_files)
    proc: subprocess.Popen[bytes] | None = None
    host: str = "127.0.0.1"

    def __post_init__(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        lines = [
            "per_listener_settings false",
            f"listener {self.port} {self.host}",
            "persistence false",
            "user root",  # running as root: do not drop to a user that cannot read tmp_path
            "log_dest stderr",
            "log_type all",
        ]
        if self.users:
            passwd = self.directory / "passwd"
            for i, (user, password) in enumerate(self.users.items()):
                create = ["-c"] if i == 0 else []
                subprocess.run(
                    [MOSQUITTO_PASSWD, "-b", *create, str(passwd), user, password],
                    check=True,
                    capture_output=True,
                )
            lines += ["allow_anonymous false", f"password_file {passwd}"]
        else:
            lines.append("allow_anonymous true")
        if self.tls_port is not None:
            ca, cert, key = tls_files(self.directory)
            lines += [
                f"listener {self.tls_port} {self.host}",
                f"cafile {ca}",
                f"certfile {cert}",
                f"keyfile {key}",
            ]
        self.config = self.directory / "mosquitto.conf"
        self.config.write_text("\n".join(lines) + "\n")
        self.log = self.directory / "mosquitto.log"

    def url(
        self, *, prefix: str = "test", user: str | None = None, password: str | None = None
    ) -> str:
        auth = f"{user}:{password}@" if user is not None else ""
        return f"mqtt://{auth}{self.host}:{self.port}/{prefix}"

    def start(self) -> None:
        """Start and wait until the port accepts connections (blocking; use to_thread in tests)."""
        assert self.proc is None or self.proc.poll() is not None
        with self.log.open("ab") as out:
            self.proc = subprocess.Popen(
                [MOSQUITTO, "-c", str(self.config)], stdout=out, stderr=subprocess.STDOUT
            )
        deadline = time.monotonic() + _READY_S
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"mosquitto exited: {self.log.read_text()[-2000:]}")
            try:
                with socket.create_connection((self.host, self.port), timeout=0.5):
                    return
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def stop(self) -> None:
        """Kill the broker at once, as a crash would."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def restart(self) -> None:
        self.stop()
        self.start()


def make_bridge(broker: Broker, *, params: MqttParams = FAST, **kwargs: Any) -> MqttBridge:
    url = kwargs.pop("url", None) or broker.url()
    return MqttBridge(url, mission_name=MISSION, grid=GRID, origin=ORIGIN, params=params, **kwargs)


@contextlib.asynccontextmanager
async def running(bridge: MqttBridge) -> AsyncIterator[asyncio.Task[None]]:
    """The bridge's run() as a named task; it must still be running when the block ends."""
    task = asyncio.create_task(bridge.run(), name="mqtt")
    try:
        yield task
        assert not task.done(), "run() returned or raised"
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            async with asyncio.timeout(10):
                await task


async def eventually(condition: Callable[[], bool], *, timeout_s: float = 10.0) -> None:
    """Wait until `condition()` holds (checked every 20 ms), or fail."""
    async with asyncio.timeout(timeout_s):
        while not condition():  # noqa: ASYNC110 (the bridge's counters have no events)
            await asyncio.sleep(0.02)


@dataclass(frozen=True)
class Seen:
    topic: str
    doc: Any
    retain: bool


class Listener:
    """A third-party subscriber (plain aiomqtt) recording everything it receives."""

    def __init__(self, client: aiomqtt.Client) -> None:
        self.client = client
        self.seen: list[Seen] = []

    async def wait_for(
        self,
        topic: str,
        where: Callable[[Any], bool] = lambda doc: True,
        *,
        timeout_s: float = 10.0,
    ) -> Seen:
        """The first message (already seen or coming) on `topic` (wildcards allowed) matching."""
        for s in self.seen:
            if aiomqtt.Topic(s.topic).matches(topic) and where(s.doc):
                return s
        async with asyncio.timeout(timeout_s):
            async for message in self.client.messages:
                s = Seen(str(message.topic), json.loads(bytes(message.payload)), message.retain)
                self.seen.append(s)
                if message.topic.matches(topic) and where(s.doc):
                    return s
        raise AssertionError("unreachable")

    def on(self, topic: str) -> list[Any]:
        return [s.doc for s in self.seen if aiomqtt.Topic(s.topic).matches(topic)]


@contextlib.asynccontextmanager
async def listening(broker: Broker, topic: str = "test/#", **auth: str) -> AsyncIterator[Listener]:
    async with aiomqtt.Client(broker.host, broker.port, **auth) as client:  # type: ignore[arg-type]
        await client.subscribe(topic, qos=1)
        yield Listener(client)
