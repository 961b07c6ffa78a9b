"""Where the map is served and who may command from it: parsed and checked before take-off."""

from __future__ import annotations

import ipaddress
import os
import secrets
import socket
from dataclasses import dataclass, field
from pathlib import Path

import psutil

from bee_gcs.errors import MapConfigError

TOKEN_ENV = "BEE_GCS_MAP_TOKEN"
DEFAULT_HOST = "127.0.0.1"
WILDCARD_HOSTS = ("0.0.0.0", "::")  # every interface: the page is reached at their addresses


@dataclass(frozen=True)
class MapSettings:
    """How the operator's map is served.

    `token` is required (generated when not given) whenever the page is bound
    to anything but loopback: anyone on the field network could otherwise
    land the swarm. `viewers` lets a page without the token watch, never command.
    """

    host: str = DEFAULT_HOST
    port: int = 8080
    token: str | None = field(default=None, repr=False)
    viewers: bool = False
    rate_hz: float = 2.0
    tiles_url: str | None = None
    mbtiles: Path | None = None

    @property
    def loopback(self) -> bool:
        return is_loopback(self.host)

    def url(self, *, with_token: bool = True, host: str | None = None) -> str:
        """The page's address at `host` (default: the bound one; a wildcard: this machine)."""
        shown = host or ("127.0.0.1" if self.host in WILDCARD_HOSTS else self.host)
        if ":" in shown:
            shown = f"[{shown}]"
        query = f"/?token={self.token}" if with_token and self.token else "/"
        return f"http://{shown}:{self.port}{query}"


def page_urls(settings: MapSettings, *, with_token: bool = True) -> list[str]:
    """Where the page opens: bound to every interface, one URL per address others reach it at.

    127.0.0.1 is useless on another machine; it is given only when this machine has no
    other address.
    """
    if settings.host not in WILDCARD_HOSTS:
        return [settings.url(with_token=with_token)]
    families = {socket.AF_INET} if settings.host == "0.0.0.0" else {socket.AF_INET, socket.AF_INET6}
    found: list[str] = []
    for addresses in psutil.net_if_addrs().values():
        for address in addresses:
            if address.family not in families:
                continue
            ip = ipaddress.ip_address(address.address.split("%", 1)[0])
            # Link-local IPv6 needs a zone in the URL, which browsers do not take.
            if not (ip.is_loopback or ip.is_link_local or ip.is_unspecified):
                found.append(str(ip))
    hosts = sorted(set(found), key=lambda a: (":" in a, ipaddress.ip_address(a))) or ["127.0.0.1"]
    return [settings.url(with_token=with_token, host=host) for host in hosts]


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_bind(text: str, *, flag: str = "--map") -> tuple[str, int]:
    """`PORT`, `HOST:PORT` or `[V6]:PORT` to (host, port); MapConfigError names the flag."""
    raw = text.strip()
    host = DEFAULT_HOST
    port_text = raw
    if raw.startswith("["):
        close = raw.find("]")
        if close < 0 or not raw[close + 1 :].startswith(":"):
            raise MapConfigError(flag, f"expected [HOST]:PORT (got {text!r})")
        host, port_text = raw[1:close], raw[close + 2 :]
    elif ":" in raw:
        host, port_text = raw.rsplit(":", 1)
    if not host:
        raise MapConfigError(flag, f"empty host (got {text!r})")
    if host != "localhost":
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise MapConfigError(
                flag, f"host must be an IP address or localhost (got {host!r})"
            ) from None
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise MapConfigError(flag, f"port must be 0..65535 (got {port_text!r})")
    return host, int(port_text)


def make_settings(
    bind: str,
    *,
    viewers: bool = False,
    rate_hz: float = 2.0,
    tiles_url: str | None = None,
    mbtiles: str | Path | None = None,
    flag: str = "--map",
) -> MapSettings:
    """Settings from the CLI or mission values; the token comes from the environment or is made."""
    host, port = parse_bind(bind, flag=flag)
    token = os.environ.get(TOKEN_ENV) or None
    if token is not None and len(token) < 16:
        raise MapConfigError(TOKEN_ENV, "a map token must be at least 16 characters")
    if token is None and not is_loopback(host):
        token = secrets.token_urlsafe(18)
    if not (rate_hz > 0 and rate_hz <= 20):
        raise MapConfigError("map.rate_hz", f"must be in (0, 20] (got {rate_hz!r})")
    if tiles_url is not None and not (
        tiles_url.startswith(("http://", "https://", "/")) and "{z}" in tiles_url
    ):
        raise MapConfigError(
            "map.tiles_url",
            f"expected an http(s) URL template with {{z}}/{{x}}/{{y}} ({tiles_url!r})",
        )
    tiles_path: Path | None = None
    if mbtiles is not None:
        tiles_path = Path(mbtiles)
        if not tiles_path.is_file():
            raise MapConfigError("map.mbtiles", f"{tiles_path}: no such file")
    return MapSettings(
        host=host,
        port=port,
        token=token,
        viewers=viewers,
        rate_hz=rate_hz,
        tiles_url=tiles_url,
        mbtiles=tiles_path,
    )


def check_bindable(settings: MapSettings) -> None:
    """Fail now, before any vehicle is touched, if the map's address cannot be listened on."""
    if settings.port == 0:
        return
    family = socket.AF_INET6 if ":" in settings.host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((settings.host, settings.port))
        except OSError as exc:
            raise MapConfigError(
                "--map", f"cannot listen on {settings.host}:{settings.port} ({exc.strerror})"
            ) from exc
