"""Output paths checked before any work starts: the one checker every subcommand's flags use.

A command that would compute for minutes and then fail to write its result, or
write it somewhere else, must instead stop at once with one line naming the
flag and the problem. The CLI calls these for every output flag it has (and
for defaults it fills in) before it loads logs or connects to anything:

    check_output_file("--json", args.json)
    check_output_file("--heatmap", args.heatmap, suffixes=report.IMAGE_SUFFIXES)
    check_output_dir("--out", out_dir, not_holding=FLIGHT_FILES)  # not an earlier flight's

Each raises OutputPathError (an InputError: exit 2). Nothing is left behind:
the probes that prove a place writable are removed again.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Collection
from pathlib import Path

from bee_gcs.errors import OutputPathError


def check_output_file(flag: str, path: Path, *, suffixes: Collection[str] = ()) -> None:
    """`path` can be written as a file; with `suffixes` (".png", ...), it must end in one."""
    if path.is_dir():
        raise OutputPathError(flag, path, "is a directory; a file name is wanted")
    if suffixes:
        suffix = path.suffix.lower()
        if not suffix:
            raise OutputPathError(
                flag, path, f"no file extension: say which format ({_listed(suffixes)})"
            )
        if suffix not in suffixes:
            raise OutputPathError(
                flag, path, f"{suffix} is not a format this writes ({_listed(suffixes)})"
            )
    if path.exists():
        try:
            with path.open("ab"):
                pass  # append mode: proves it writable without touching its contents
        except OSError as exc:
            raise OutputPathError(flag, path, _reason(exc)) from exc
        return
    _check_creatable(flag, path, path.parent)


def check_output_dir(flag: str, path: Path, *, not_holding: Collection[str] = ()) -> None:
    """`path` is a directory that can be written into, or one that can be created;
    with `not_holding`, one that holds none of those names (an earlier run's outputs)."""
    if path.exists() and not path.is_dir():
        raise OutputPathError(flag, path, "is a file; a directory is wanted")
    held = sorted(name for name in not_holding if (path / name).exists())
    if held:
        raise OutputPathError(
            flag, path, f"holds an earlier run already ({', '.join(held)}); give a new folder"
        )
    _check_creatable(flag, path, path)


def _check_creatable(flag: str, path: Path, folder: Path) -> None:
    """Entries can be made in `folder`, or in the nearest existing folder above it."""
    existing = folder
    while not existing.exists():
        if existing.is_symlink():
            raise OutputPathError(flag, path, f"{existing} is a broken symbolic link")
        existing = existing.parent
    if not existing.is_dir():
        raise OutputPathError(flag, path, f"{existing} is a file, not a directory")
    try:
        # A real probe, not os.access: root passes access checks on /proc and on
        # read-only file systems, where creating anything still fails.
        probe = tempfile.mkdtemp(prefix=".bee-gcs-probe-", dir=existing)
    except OSError as exc:
        raise OutputPathError(flag, path, f"cannot write in {existing}: {_reason(exc)}") from exc
    os.rmdir(probe)


def _reason(exc: OSError) -> str:
    return (exc.strerror or str(exc)).lower()


def _listed(suffixes: Collection[str]) -> str:
    return ", ".join(sorted(suffixes))
