"""Checkpoints: an SB3 ``PPO`` zip plus herdctl's state, so that training resumes where it stopped.

The zip is SB3's own (``PPO.load`` reads it unchanged) with one extra entry, ``herdctl.json``: the composed
config, the curriculum level and its promotion tally, agent-steps, the return normaliser's statistics and
each world's episode counter. Files are written to a temporary name and renamed, so a crash mid-save never
leaves a half-written checkpoint under the real name.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

from herdctl.errors import HerdctlError

STATE_ENTRY = "herdctl.json"
FORMAT = 1


class CheckpointError(HerdctlError):
    """A checkpoint is missing, not a herdctl checkpoint, or damaged."""


def save_checkpoint(model: Any, path: Path, state: dict[str, Any]) -> Path:
    """Write ``model`` (an SB3 algorithm) and ``state`` to ``path`` atomically; returns ``path``."""
    buffer = io.BytesIO()
    model.save(buffer)
    with zipfile.ZipFile(buffer, "a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(STATE_ENTRY, json.dumps({"format": FORMAT, **state}, allow_nan=False))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    with open(tmp, "wb") as fh:
        fh.write(buffer.getvalue())
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def read_state(path: str | Path) -> dict[str, Any]:
    """herdctl's state of a checkpoint; :class:`CheckpointError` if it is not a readable one."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}: the file does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if STATE_ENTRY not in names or "data" not in names:
                raise CheckpointError(
                    f"{path} is not a complete herdctl checkpoint (damaged, or not written by herdctl): "
                    f"it lacks {STATE_ENTRY!r} or SB3's 'data' entry"
                )
            state = json.loads(archive.read(STATE_ENTRY))
            bad = archive.testzip()
            if bad is not None:
                raise CheckpointError(f"checkpoint {path} is damaged: entry {bad!r} fails its CRC check")
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise CheckpointError(f"checkpoint {path} is damaged or not a zip file: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint {path} has a damaged {STATE_ENTRY}: {exc}") from exc
    found = state.get("format") if isinstance(state, dict) else None
    if found != FORMAT:
        raise CheckpointError(f"checkpoint {path} has state format {found!r}: herdctl reads format {FORMAT}")
    return state


def latest_checkpoint(folder: Path) -> Path | None:
    """The checkpoint with the most agent-steps in ``folder`` (None if there is none)."""
    best: tuple[int, float, Path] | None = None
    for path in folder.glob("*.zip"):
        try:
            steps = int(read_state(path).get("agent_steps", 0))
        except CheckpointError:
            continue  # a damaged file is skipped here; it is reported when opened directly
        key = (steps, path.stat().st_mtime, path)
        if best is None or key[:2] > best[:2]:
            best = key
    return None if best is None else best[2]
