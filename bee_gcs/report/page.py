"""The report's index.html: tables, images and links in one page that opens from disk."""

from __future__ import annotations

import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path


def write_index(
    path: Path,
    *,
    title: str,
    summary: Mapping[str, object],
    tables: Mapping[str, tuple[Sequence[str], Sequence[Sequence[object]]]],
    files: Sequence[tuple[str, str]],
) -> list[str]:
    """A self-contained index.html next to the report files; it opens from disk.

    `files` are (file name, caption) pairs in the same folder: images are shown,
    other files linked; names that do not exist are left out (returned), so the
    page never references a missing file.
    """
    folder = path.parent
    missing = [name for name, _ in files if not (folder / name).is_file()]
    esc = html.escape
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title>",
        "<style>body{font-family:sans-serif;margin:1.5em;max-width:1100px}"
        "table{border-collapse:collapse;margin:0.5em 0 1.5em}"
        "td,th{border:1px solid #ccc;padding:2px 8px;text-align:left;font-size:0.9em}"
        "img{max-width:100%;border:1px solid #eee;margin:0.3em 0}"
        "figure{margin:0 0 1.2em}</style>",
        "</head><body>",
        f"<h1>{esc(title)}</h1>",
        "<table>",
    ]
    for key, value in summary.items():
        parts.append(f"<tr><th>{esc(str(key))}</th><td>{esc(_cell(value))}</td></tr>")
    parts.append("</table>")
    for name, (header, rows) in tables.items():
        parts.append(f"<h2>{esc(name)}</h2><table><tr>")
        parts.extend(f"<th>{esc(h)}</th>" for h in header)
        parts.append("</tr>")
        for row in rows:
            parts.append("<tr>" + "".join(f"<td>{esc(_cell(v))}</td>" for v in row) + "</tr>")
        parts.append("</table>")
    links = []
    for name, caption in files:
        if name in missing:
            continue
        href = esc(name, quote=True)
        if os.path.splitext(name)[1].lower() == ".html":
            parts.append(
                f'<figure><iframe src="{href}" title="{esc(caption, quote=True)}" '
                'style="width:100%;height:640px;border:1px solid #ccc"></iframe>'
                f"<figcaption>{esc(caption)}</figcaption></figure>"
            )
        elif os.path.splitext(name)[1].lower() in (".png", ".svg", ".jpg"):
            parts.append(
                f'<figure><img src="{href}" alt="{esc(caption, quote=True)}">'
                f"<figcaption>{esc(caption)}</figcaption></figure>"
            )
        else:
            links.append(f'<li><a href="{href}">{esc(name)}</a>: {esc(caption)}</li>')
    if links:
        parts.append("<h2>Files</h2><ul>" + "".join(links) + "</ul>")
    parts.append("</body></html>")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return missing


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return _decimal(value)
    if isinstance(value, (list, tuple)):
        return ", ".join(_cell(v) for v in value)
    return str(value)


def _decimal(value: float) -> str:
    """Every number of a page to the same 0.01, at least one decimal: 186.0, 7.5, 0.25."""
    text = f"{value:.2f}".rstrip("0")
    return text + "0" if text.endswith(".") else text
