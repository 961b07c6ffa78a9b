"""The map as one self-contained HTML file: a report's final map that opens from disk."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from typing import Any

from bee_gcs.map.server import static_bytes

_LEAFLET = "vendor/leaflet/"


def _leaflet_css() -> str:
    """Leaflet's CSS with its images inlined, so nothing is fetched from file://."""
    css = static_bytes(_LEAFLET + "leaflet.css").decode()

    def inline(match: re.Match[str]) -> str:
        png = static_bytes(_LEAFLET + "images/" + match.group(1))
        return f"url(data:image/png;base64,{base64.b64encode(png).decode()})"

    return re.sub(r"url\(images/([\w-]+\.png)\)", inline, css)


def _script(text: str) -> str:
    # A "</script" inside the data would end the element early.
    return text.replace("</script", "<\\/script")


def static_map_html(mission: dict[str, Any], frame: dict[str, Any]) -> str:
    """index.html with Leaflet, the app and one frame inlined."""
    page = static_bytes("index.html").decode()
    data = json.dumps({"mission": mission, "frame": frame}, allow_nan=False)
    head = f"<style>{_leaflet_css()}</style>\n<style>{static_bytes('app.css').decode()}</style>"
    scripts = (
        f"<script>window.BEE_STATIC = {_script(data)};</script>\n"
        f"<script>{_script(static_bytes(_LEAFLET + 'leaflet.js').decode())}</script>\n"
        f"<script>{_script(static_bytes('app.js').decode())}</script>"
    )
    page = re.sub(
        r'<link rel="stylesheet" href="static/vendor/leaflet/leaflet.css">\s*'
        r'<link rel="stylesheet" href="static/app.css">',
        lambda _: head,
        page,
    )
    page = re.sub(
        r'<script src="static/vendor/leaflet/leaflet.js"></script>\s*'
        r'<script src="static/app.js"></script>',
        lambda _: scripts,
        page,
    )
    return page


def write_static_map(path: Path, mission: dict[str, Any], frame: dict[str, Any]) -> None:
    path.write_text(static_map_html(mission, frame), encoding="utf-8")
