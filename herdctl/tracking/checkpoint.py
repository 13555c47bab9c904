"""Checkpoints: an SB3 ``PPO`` zip plus herdctl's state, so that training resumes where it stopped.

The zip is SB3's own (``PPO.load`` reads it unchanged: the policy, Adam's state, the step counters and the
last observations) with two extra entries:

- ``herdctl.json``: the composed config, the curriculum level the checkpoint was taken in and the level to
  train next (a level's checkpoint is taken once it has finished, so it names the following one), the
  promotion tally, agent-steps, the callback's counters, the return normaliser's statistics, the layout of
  the observation, and the NumPy, torch and Python random streams' small parts;
- ``herdctl-arrays.npz`` (format 2): the arrays, bit for bit: the random streams' states, the normaliser's
  running return of every slot, and every world's episode in progress (``env/...``, see
  :meth:`herdctl.env.HerdingVecEnv.get_state`).

Files are written to a temporary name and renamed (:mod:`herdctl.tracking.atomic`), so a crash mid-save
never leaves a half-written checkpoint under the real name. Format 1 files (``herdctl.json`` only) are still
read.

This module sits below both training (which writes checkpoints) and control and evaluation (which read
them), so that neither has to import the other to open one; it knows SB3's zip format, not herdctl's
networks.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from herdctl.errors import HerdctlError
from herdctl.tracking.atomic import PARTIAL_SUFFIX, write_atomic

if TYPE_CHECKING:
    from stable_baselines3 import PPO

STATE_ENTRY = "herdctl.json"
ARRAYS_ENTRY = "herdctl-arrays.npz"
FORMAT = 2
READABLE_FORMATS = (1, 2)


class CheckpointError(HerdctlError):
    """A checkpoint is missing, not a herdctl checkpoint, or damaged."""


def save_checkpoint(
    model: Any,
    path: Path,
    state: dict[str, Any],
    arrays: Mapping[str, np.ndarray] | None = None,
    *,
    overwrite: bool = True,
) -> Path:
    """Write ``model`` (an SB3 algorithm), ``state`` and ``arrays`` to ``path`` atomically; returns ``path``.

    :param overwrite: replace an existing file; False refuses to (a finished level's checkpoint is kept).
    """
    if not overwrite and path.exists():
        raise CheckpointError(f"{path} exists and is never rewritten (a finished level's checkpoint)")
    buffer = io.BytesIO()
    model.save(buffer)
    with zipfile.ZipFile(buffer, "a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(STATE_ENTRY, json.dumps({"format": FORMAT, **state}, allow_nan=False))
        if arrays:
            packed = io.BytesIO()
            np.savez(packed, **arrays)
            archive.writestr(ARRAYS_ENTRY, packed.getvalue())
    return write_atomic(path, buffer.getvalue())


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
    if found not in READABLE_FORMATS:
        allowed = ", ".join(map(str, READABLE_FORMATS))
        raise CheckpointError(
            f"checkpoint {path} has state format {found!r}: herdctl reads formats {allowed}"
        )
    return state


def read_arrays(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays a checkpoint carries (none for format 1); :class:`CheckpointError` if unreadable."""
    try:
        with zipfile.ZipFile(path) as archive:
            if ARRAYS_ENTRY not in archive.namelist():
                return {}
            with np.load(io.BytesIO(archive.read(ARRAYS_ENTRY)), allow_pickle=False) as packed:
                return {name: packed[name] for name in packed.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path} has damaged arrays ({ARRAYS_ENTRY}): {exc}") from exc


def next_level(state: dict[str, Any], path: Path) -> int:
    """The curriculum level (0-based) a run resumed from this checkpoint trains next.

    Format 2 records it. A format 1 level checkpoint (``level-<k>-<name>.zip``) recorded the level it had
    finished, so the next is the one after; any other format 1 checkpoint was taken inside its level.
    """
    if "next_level" in state:
        return int(state["next_level"])
    level = int(state.get("level", 0))
    return level + 1 if path.name.startswith("level-") else level


def checkpoints_by_recency(folder: Path) -> list[tuple[Path, dict[str, Any] | CheckpointError]]:
    """Every ``.zip`` in ``folder``, newest first (most agent-steps, then the latest written), each with its
    state or the error that makes it unreadable (those last)."""
    found: list[tuple[tuple[int, int, float], Path, dict[str, Any] | CheckpointError]] = []
    for path in folder.glob("*.zip"):
        try:
            state: dict[str, Any] | CheckpointError = read_state(path)
            assert isinstance(state, dict)
            key = (1, int(state.get("agent_steps", 0)), path.stat().st_mtime)
        except CheckpointError as exc:
            state, key = exc, (0, 0, 0.0)
        found.append((key, path, state))
    found.sort(key=lambda item: item[0], reverse=True)
    return [(path, state) for _, path, state in found]


def latest_checkpoint(folder: Path) -> Path | None:
    """The readable checkpoint with the most agent-steps in ``folder`` (None if there is none)."""
    for path, state in checkpoints_by_recency(folder):
        if isinstance(state, dict):
            return path
    return None


def remove_partial_writes(folder: Path) -> list[Path]:
    """Delete the temporary files of checkpoint writes that a killed process left (``.<name>.<pid>.partial``,
    and ``.<name>.partial`` from revisions before :mod:`herdctl.tracking.atomic`)."""
    removed = []
    for tmp in folder.glob(f".*.zip*{PARTIAL_SUFFIX}"):
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


class LayoutSlice(Protocol):
    """One named block of an observation (:class:`herdctl.env.layout.Slice` is one)."""

    @property
    def name(self) -> str: ...
    @property
    def offset(self) -> int: ...
    @property
    def length(self) -> int: ...


def layout_record(layout: Iterable[LayoutSlice]) -> list[dict[str, Any]]:
    """The ``observation_layout`` entry of a checkpoint's state: each slice's name, offset and length."""
    return [{"name": s.name, "offset": s.offset, "length": s.length} for s in layout]


def check_layout(
    path: str | Path, state: Mapping[str, Any], layout: Iterable[LayoutSlice], remedy: str
) -> None:
    """Refuse a checkpoint whose actor was trained on another observation layout than ``layout``.

    :raises CheckpointError: naming the first slice that differs, both sizes and ``remedy`` (what to do).
    """
    saved = [(s["name"], s["offset"], s["length"]) for s in state.get("observation_layout", [])]
    current = [(s.name, s.offset, s.length) for s in layout]
    if saved == current:
        return
    differ = next(
        (f"{a} vs {b}" for a, b in zip(saved, current, strict=False) if a != b),
        f"{len(saved)} slices vs {len(current)}",
    )
    raise CheckpointError(
        f"checkpoint {path} was trained on another observation layout ({differ}; checkpoint "
        f"{sum(s[2] for s in saved)} values, this config {sum(s[2] for s in current)}): {remedy}"
    )


def load_zip(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """SB3's ``data`` (the algorithm's attributes) and ``params`` (the state dicts) of a checkpoint, on the
    CPU; :class:`CheckpointError` if SB3 cannot read them."""
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        data, params, _ = load_from_zip_file(path, device="cpu", print_system_info=False)
    except Exception as exc:  # SB3 raises many kinds for a damaged archive
        raise CheckpointError(f"checkpoint {path} cannot be loaded: {type(exc).__name__}: {exc}") from exc
    return data or {}, params or {}


def load_ppo(path: str | Path) -> PPO:
    """The whole SB3 ``PPO`` of a checkpoint, on the CPU; :class:`CheckpointError` if SB3 cannot load it."""
    from stable_baselines3 import PPO

    try:
        return PPO.load(path, device="cpu")
    except Exception as exc:  # SB3 raises many kinds for a damaged archive
        raise CheckpointError(f"checkpoint {path} cannot be loaded: {type(exc).__name__}: {exc}") from exc
