"""Who may reach the map: the Host and Origin a request carries, the token and its cookie.

Every request passes here before any handler. A web page the operator has
open elsewhere can point a name of its own at 127.0.0.1 (DNS rebinding) and
would then be "same-origin" with the map; the Host header names that foreign
name, so a Host that is not one the server is reached at gets 421 and nothing
else. A foreign Origin (another site's fetch or WebSocket) gets 403. The token
travels once in the page's URL and is then moved into an HttpOnly,
SameSite=Strict cookie, so it stays out of the address bar, the history and
every later request URL.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import socket
from dataclasses import dataclass
from urllib.parse import urlsplit

from aiohttp import hdrs, web

from bee_gcs.map.settings import WILDCARD_HOSTS, MapSettings

log = logging.getLogger(__name__)

_MAX_WARNED = 16  # foreign host names logged, each once: a hostile page cannot flood the log


@dataclass(frozen=True)
class Verdict:
    """What a request may do: `role` operator or viewer, else the refusal to send instead."""

    role: str = ""
    refusal: web.Response | None = None


def _refuse(status: int, text: str) -> Verdict:
    return Verdict(refusal=web.Response(status=status, text=f"{status}: {text}\n"))


def host_name(header: str) -> str:
    """The name part of a Host header: no port, no brackets, lower case, no trailing dot."""
    text = header.strip().lower()
    if text.startswith("["):
        return text[1 : text.find("]")] if "]" in text else ""
    if text.count(":") == 1:
        text = text.split(":", 1)[0]
    return text.rstrip(".")


def _ip(text: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        ip = ipaddress.ip_address(text.split("%", 1)[0])
    except ValueError:
        return None
    mapped = ip.ipv4_mapped if isinstance(ip, ipaddress.IPv6Address) else None
    return mapped or ip


class MapGuard:
    """Decides each request from its Host, Origin and token; see the module docstring."""

    def __init__(self, settings: MapSettings, *, port: int) -> None:
        self.settings = settings
        self.cookie = f"bee_gcs_map_{port}"  # cookies ignore ports: one name per server
        names = {"localhost"}
        if settings.host in WILDCARD_HOSTS:
            # The operator may type this machine's own name; no foreign page can send it.
            short = socket.gethostname().lower()
            names |= {short, f"{short}.local"}
        else:
            names.add(settings.host.lower())
        self._names = frozenset(names)
        self._warned: set[str] = set()

    def host_allowed(self, request: web.Request) -> bool:
        """The Host names the server: a name it answers to, or the address it was reached at."""
        name = host_name(request.headers.get(hdrs.HOST, ""))
        if name in self._names:
            return True
        sockname = (
            None if request.transport is None else request.transport.get_extra_info("sockname")
        )
        local = None if not sockname else _ip(str(sockname[0]))
        return local is not None and _ip(name) == local

    def judge(self, request: web.Request) -> Verdict:
        if not self.host_allowed(request):
            self._warn("host", request.headers.get(hdrs.HOST, "(none)"))
            return _refuse(421, "this map answers only at its own address")
        origin = request.headers.get(hdrs.ORIGIN)
        if origin is not None and origin != f"{request.scheme}://{request.host}":
            self._warn("origin", origin)
            return _refuse(403, "cross-origin request refused")
        token = self.settings.token
        if token is None:
            return Verdict(role="operator")
        offered = request.query.get("token")
        if offered is not None:
            if not _matches(offered, token):
                return _refuse(401, "wrong map token")
            return Verdict(refusal=self._into_cookie(request, token))
        offered = (
            request.cookies.get(self.cookie)
            or request.headers.get(hdrs.AUTHORIZATION, "").removeprefix("Bearer ").strip()
        )
        if offered and _matches(offered, token):
            return Verdict(role="operator")
        if self.settings.viewers:
            return Verdict(role="viewer")
        return _refuse(401, "a valid map token is required")

    def _into_cookie(self, request: web.Request, token: str) -> web.Response:
        """The same address without the token, which is now in a cookie no script can read."""
        url = request.rel_url
        kept = url.with_query([(k, v) for k, v in url.query.items() if k != "token"])
        response = web.Response(status=303, headers={hdrs.LOCATION: str(kept)})
        response.headers[hdrs.CACHE_CONTROL] = "no-store"
        response.set_cookie(self.cookie, token, path="/", httponly=True, samesite="Strict")
        return response

    def _warn(self, what: str, value: str) -> None:
        if value in self._warned or len(self._warned) >= _MAX_WARNED:
            return
        self._warned.add(value)
        log.warning("map: refused a request with foreign %s %r", what, value[:100])


def _matches(offered: str, token: str) -> bool:
    return hmac.compare_digest(offered.encode(), token.encode())


def content_security_policy(settings: MapSettings) -> str:
    """Only the page's own origin: heat layers are drawn into data: images, tiles as set."""
    images = ["'self'", "data:"]
    if settings.tiles_url is not None and "://" in settings.tiles_url:
        images.append(_tile_source(settings.tiles_url))
    return "; ".join(
        (
            "default-src 'self'",
            f"img-src {' '.join(images)}",
            "object-src 'none'",
            "base-uri 'none'",
            "form-action 'none'",
            "frame-ancestors 'none'",
        )
    )


def _tile_source(url: str) -> str:
    """A CSP source for a tile URL template: `{s}.host` is `*.host`; other braces: the scheme."""
    parts = urlsplit(url)
    host = parts.netloc
    if host.startswith("{") and "}." in host:
        host = "*." + host.split("}.", 1)[1]
    if "{" in host or "}" in host:
        return f"{parts.scheme}:"
    return f"{parts.scheme}://{host}"


def secure_headers(response: web.StreamResponse, policy: str) -> None:
    response.headers["Content-Security-Policy"] = policy
    response.headers["Referrer-Policy"] = "no-referrer"
    response.headers["X-Content-Type-Options"] = "nosniff"
