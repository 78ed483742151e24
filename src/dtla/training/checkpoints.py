"""Model checkpoints: written atomically, refused clearly when missing, truncated or stale."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch

from dtla.atomic import atomic_path
from dtla.data.trajectories import DataError

CHECKPOINT_FORMAT_VERSION = 1


def save_checkpoint(path: str | Path, kind: str, config: dict[str, Any], state_dict: dict[str, Any]) -> None:
    """Save ``state_dict`` with its ``kind`` (e.g. ``"expert"``) and the config that rebuilds the model."""
    payload = {
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "kind": kind,
        "config": config,
        "state_dict": state_dict,
    }
    # Serialise to memory first: torch.save names the archive's root folder after the file,
    # and the temporary file's random name would make reruns differ byte for byte.
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getvalue())


def load_checkpoint(path: str | Path, kind: str) -> dict[str, Any]:
    """Load a checkpoint of the given ``kind``; raise :class:`DataError` if it cannot be used."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"model file {path} is missing: run the stage that makes it (`dvc repro`)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises several types for a truncated zip
        raise DataError(f"model file {path} is truncated or corrupt ({type(error).__name__}): rerun `dvc repro`") from None
    if not isinstance(payload, dict) or payload.get("format_version") != CHECKPOINT_FORMAT_VERSION:
        found = payload.get("format_version") if isinstance(payload, dict) else None
        raise DataError(
            f"model file {path} has format version {found}, this code reads "
            f"{CHECKPOINT_FORMAT_VERSION}: rerun `dvc repro`"
        )
    if payload.get("kind") != kind:
        raise DataError(f"model file {path} holds a {payload.get('kind')!r} model, expected {kind!r}")
    return payload
