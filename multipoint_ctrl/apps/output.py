"""Run folders that hold one complete run or the previous one: outputs staged aside, moved in at the end, a marker last.

A run writes into a hidden staging folder inside ``out_dir``. Only when everything is written are
the files moved into ``out_dir``, the previous run's files that this run did not remake removed,
and ``run_complete.json`` written last, listing the run's files. An interrupted run (Ctrl-C, an
error) removes its staging folder and leaves ``out_dir`` as it was: the previous run, whole, with
its marker.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..errors import InputError

__all__ = ["MARKER", "staged_output", "check_out_dir", "run_files"]

#: written last into a finished run's folder: ``{"complete": true, "finished", "command", "files"}``
MARKER = "run_complete.json"
_STAGE_PREFIX = ".partial-"


def check_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    """The output folder as a path; an empty name is refused (it would mean the current folder).

    Args:
        out_dir: the folder's name.

    Returns:
        ``out_dir`` as a :class:`~pathlib.Path`.

    Raises:
        InputError: an empty name.
    """
    text = os.fspath(out_dir)
    if not str(text).strip():
        raise InputError(f"out_dir: expected a folder name (e.g. 'out'), got {text!r}")
    return Path(text)


def run_files(out_dir: str | os.PathLike[str]) -> list[str] | None:
    """The files of the complete run in ``out_dir``, as its marker lists them.

    Args:
        out_dir: a run folder.

    Returns:
        The paths relative to ``out_dir``, or None where no complete run is there.
    """
    marker = Path(out_dir) / MARKER
    try:
        data = json.loads(marker.read_text())
    except (OSError, ValueError):
        return None
    files = data.get("files") if isinstance(data, dict) and data.get("complete") is True else None
    return [str(f) for f in files] if isinstance(files, list) else None


def _publish(stage: Path, out: Path, command: str) -> list[str]:
    new = sorted(str(p.relative_to(stage)) for p in stage.rglob("*") if p.is_file())
    old = run_files(out) or []
    (out / MARKER).unlink(missing_ok=True)
    root = out.resolve()
    for name in set(old) - set(new):
        target = (out / name).resolve()
        if root in target.parents and target.is_file():
            target.unlink()
    for name in new:
        target = out / name
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage / name, target)
    for folder in sorted({(out / n).parent for n in set(old) - set(new)}, key=lambda p: -len(p.parts)):
        with contextlib.suppress(OSError):
            if folder != out:
                folder.rmdir()  # only where empty
    marker = {
        "complete": True,
        "finished": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "command": command,
        "files": new,
    }
    (out / MARKER).write_text(json.dumps(marker, indent=2) + "\n")
    return new


@contextlib.contextmanager
def staged_output(out_dir: str | os.PathLike[str], command: str = "") -> Iterator[Path]:
    """Stage a run's files and move them into ``out_dir`` only when the block ends without error.

    Args:
        out_dir: the run folder (created).
        command: recorded in the marker.

    Yields:
        The staging folder to write every file into (its layout becomes ``out_dir``'s).

    Raises:
        InputError: an empty folder name.
    """
    out = check_out_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=_STAGE_PREFIX, dir=out))
    try:
        yield stage
        _publish(stage, out, command)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
