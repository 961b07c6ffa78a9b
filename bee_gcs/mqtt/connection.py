"""Where the broker is and how to reach it: the `mqtt://` URL and the TLS context."""

from __future__ import annotations

import ssl
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlsplit

from aiomqtt.exceptions import MqttConnectError

from bee_gcs.errors import MqttConfigError

DEFAULT_PREFIX = "bee-gcs"
_DEFAULT_PORTS = {"mqtt": 1883, "mqtts": 8883}
# CONNACK codes that mean "your credentials": MQTT 3.1.1 (4, 5) and MQTT 5 (134, 135).
_AUTH_CODES = frozenset({4, 5, 134, 135})


@dataclass(frozen=True)
class MqttUrl:
    """A parsed `mqtt://[user:pass@]host:port/prefix` (or `mqtts://`)."""

    tls: bool
    host: str
    port: int
    prefix: str
    username: str | None = None
    password: str | None = None

    def __repr__(self) -> str:
        return f"MqttUrl({self.redacted!r})"

    @property
    def redacted(self) -> str:
        """The URL without the password, for logs."""
        user = f"{self.username}@" if self.username is not None else ""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'mqtts' if self.tls else 'mqtt'}://{user}{host}:{self.port}/{self.prefix}"


def parse_url(url: str, *, field: str = "mqtt.url") -> MqttUrl:
    """Parse and validate an MQTT URL; MqttConfigError naming `field` if it is bad."""

    def bad(message: str) -> MqttConfigError:
        return MqttConfigError(field, f"{message} (got {_redact(url)!r})")

    try:
        parts = urlsplit(url.strip())
        port = parts.port
    except ValueError as exc:
        raise bad(f"not an MQTT URL like mqtt://[user:pass@]host:port/prefix: {exc}") from exc
    if parts.scheme not in _DEFAULT_PORTS:
        raise bad("the scheme must be mqtt:// or mqtts://")
    if not parts.hostname:
        raise bad("no host: write mqtt://host:port/prefix")
    if "#" in url:
        raise bad("no # allowed: a topic prefix has no wildcards; write a # in a password as %23")
    if parts.query:
        raise bad("no ?query allowed")
    if port == 0:
        raise bad("the port must be 1..65535")
    if parts.password is not None and not parts.username:
        raise bad("a password needs a user name (user:pass@host)")
    prefix = parts.path.strip("/") or DEFAULT_PREFIX
    if any(c in prefix for c in "+\0"):
        raise bad("the topic prefix may not contain + or NUL")
    if "" in prefix.split("/"):
        raise bad("the topic prefix has an empty level (//)")
    return MqttUrl(
        tls=parts.scheme == "mqtts",
        host=parts.hostname,
        port=port or _DEFAULT_PORTS[parts.scheme],
        prefix=prefix,
        username=unquote(parts.username) if parts.username else None,
        password=unquote(parts.password) if parts.password is not None else None,
    )


def _redact(url: str) -> str:
    scheme, sep, rest = url.partition("://")
    auth, at, host = rest.rpartition("@")
    if not (sep and at):
        return url
    user = auth.partition(":")[0]
    return f"{scheme}://{user}:***@{host}"


def tls_context(url: MqttUrl, ca_file: str | None) -> ssl.SSLContext | None:
    """The TLS context for `mqtts://` (system CAs, or `ca_file`); None for plain `mqtt://`."""
    if not url.tls:
        if ca_file is not None:
            raise MqttConfigError("mqtt.ca_file", f"only for mqtts:// URLs (got {ca_file!r})")
        return None
    if ca_file is not None and not Path(ca_file).is_file():
        raise MqttConfigError("mqtt.ca_file", f"no such file (got {ca_file!r})")
    try:
        context = ssl.create_default_context(cafile=ca_file)
    except (ssl.SSLError, OSError) as exc:
        raise MqttConfigError(
            "mqtt.ca_file", f"not a PEM CA bundle: {exc} (got {ca_file!r})"
        ) from exc
    context.sslsocket_class = _ClosingSSLSocket
    return context


class _ClosingSSLSocket(ssl.SSLSocket):
    """paho-mqtt 2.2 leaves the socket of a failed TLS handshake open: close it here."""

    def do_handshake(self, block: bool = False) -> None:
        try:
            super().do_handshake(block)
        except (ssl.SSLWantReadError, ssl.SSLWantWriteError):
            raise
        except OSError:
            self.close()
            raise


def is_auth_failure(error: Exception | None) -> bool:
    """Whether a failed connect was the broker refusing the credentials."""
    rc = getattr(error, "rc", None)
    return isinstance(error, MqttConnectError) and getattr(rc, "value", rc) in _AUTH_CODES
