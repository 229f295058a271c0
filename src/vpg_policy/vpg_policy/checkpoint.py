"""Atomic, verifiable checkpoints of a Trainer: weights, optimiser state, iteration, replay buffer.

Saved with ``torch.save`` to a temporary file in the same folder, fsynced, then ``os.replace``d
over the target, so a crash never leaves half a checkpoint under the real name. Loaded with
``torch.load(weights_only=True)`` (no code runs from the file); a SHA-256 digest over every
tensor and value catches edited bytes that would still unpickle, and the architecture string
catches a checkpoint of another network, method or rotation count.
"""
from __future__ import annotations

import hashlib
import logging
import os
import pathlib
import pickle
import warnings
from typing import Any

import numpy as np
import torch

from .replay import ReplayBuffer, ReplayEntry

LOG = logging.getLogger(__name__)
FORMAT = "vpg_policy.checkpoint/1"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: missing, damaged, tampered with or of another architecture."""


def _digest(value: Any, h: "hashlib._Hash") -> None:
    if isinstance(value, dict):
        for key in sorted(value, key=str):
            h.update(b"k" + str(key).encode())
            _digest(value[key], h)
    elif isinstance(value, (list, tuple)):
        h.update(b"l%d" % len(value))
        for item in value:
            _digest(item, h)
    elif isinstance(value, torch.Tensor):
        t = value.detach().cpu()
        h.update(f"t{t.dtype}{tuple(t.shape)}".encode())
        # Logical element order, whatever the memory format (channels_last weights included).
        h.update(t.contiguous().reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    else:
        h.update(b"v" + repr(value).encode())


def payload_digest(payload: dict) -> str:
    h = hashlib.sha256()
    _digest({k: v for k, v in payload.items() if k != "sha256"}, h)
    return h.hexdigest()


def _replay_to_tensors(replay: ReplayBuffer) -> dict[str, Any]:
    ids = sorted(replay.colors)
    entries = replay.entries
    return {
        "capacity": replay.capacity,
        "frame_ids": torch.tensor(ids, dtype=torch.int64),
        "colors": torch.from_numpy(np.stack([replay.colors[i] for i in ids])) if ids else torch.zeros(0, dtype=torch.uint8),
        "heights": torch.from_numpy(np.stack([replay.heights[i] for i in ids])) if ids else torch.zeros(0, dtype=torch.float16),
        "ints": torch.tensor([[e.frame, e.next_frame, e.primitive, e.row, e.col, e.rotation, int(e.grasp_success),
                               int(e.change_detected)] for e in entries], dtype=torch.int64).reshape(-1, 8),
        "floats": torch.tensor([[e.reward, e.label, e.surprise] for e in entries], dtype=torch.float64).reshape(-1, 3),
        "next_id": replay._next_id,
        # Which cell each sample came from and the weights version that chose it (a fleet's replay).
        "cells": [e.cell for e in entries],
        "weights_versions": torch.tensor([e.weights_version for e in entries], dtype=torch.int64),
    }


def _replay_from_tensors(data: dict[str, Any]) -> ReplayBuffer:
    replay = ReplayBuffer(int(data["capacity"]))
    for k, frame in enumerate(data["frame_ids"].tolist()):
        replay.colors[frame] = data["colors"][k].numpy().copy()
        replay.heights[frame] = data["heights"][k].numpy().copy()
        replay._refs[frame] = 0
    count = len(data["ints"])
    # Checkpoints written before cells were recorded have neither list: one unnamed cell, version unknown.
    cells = list(data.get("cells", [""] * count))
    versions = data["weights_versions"].tolist() if "weights_versions" in data else [-1] * count
    for ints, floats, cell, version in zip(data["ints"].tolist(), data["floats"].tolist(), cells, versions):
        frame, next_frame, primitive, row, col, rotation, success, change = ints
        replay.entries.append(ReplayEntry(frame, next_frame, primitive, row, col, rotation, floats[0], bool(success),
                                          bool(change), floats[1], floats[2], str(cell), int(version)))
        replay._refs[frame] += 1
        replay._refs[next_frame] += 1
    replay._next_id = int(data["next_id"])
    return replay


def save_checkpoint(trainer, path: str | os.PathLike, include_replay: bool = True) -> pathlib.Path:
    """Write ``trainer``'s state to ``path`` atomically; returns the path."""
    path = pathlib.Path(path)
    payload = {
        "format": FORMAT,
        "architecture": trainer.config.architecture(),
        "config": trainer.config.as_dict(),
        "model": trainer.network.state_dict(),
        "optimizer": trainer.optimizer.state_dict(),
        "iteration": int(trainer.iteration),
        "rng": trainer.rng.bit_generator.state,
        "replay": _replay_to_tensors(trainer.replay) if include_replay else None,
    }
    return _write_atomically(payload, path)


def without_replay(source: str | os.PathLike, destination: str | os.PathLike) -> pathlib.Path:
    """Copy checkpoint ``source`` to ``destination`` without its replay buffer: the weights a policy
    ships with (weights/*.pt, a few hundred KB, where a training checkpoint with a full replay is
    about 1 GB). The copy keeps the optimiser state and iteration, and gets its own digest."""
    payload = read_checkpoint(source)
    payload["replay"] = None
    return _write_atomically(payload, pathlib.Path(destination))


def _write_atomically(payload: dict, path: pathlib.Path) -> pathlib.Path:
    """Digest ``payload`` and write it to ``path`` through a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    payload["sha256"] = payload_digest(payload)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:
            torch.save(payload, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_checkpoint(path: str | os.PathLike, device: torch.device | str = "cpu") -> dict[str, Any]:
    """The verified payload of ``path``; raises CheckpointError saying, in one line, what is wrong."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise CheckpointError(f"checkpoint {path} is a directory, not a checkpoint file: name a .pt file in it")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist: train first, or name a saved checkpoint")
    try:
        with warnings.catch_warnings():
            # torch warns about the pickle protocol of a foreign file before refusing it anyway.
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            payload = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as error:
        # torch's own text suggests weights_only=False, i.e. running whatever the file asks for:
        # that is the attack, so its advice is not passed on.
        raise CheckpointError(f"checkpoint {path} is not a safe checkpoint: it is not made of plain tensors "
                              "(a pickle that could run code when loaded, or not a checkpoint at all), so it "
                              "was refused unread; do not load it by other means: use a checkpoint written by "
                              "`vpg train` or policy_node") from error
    except Exception as error:  # whatever a damaged file makes torch raise, the answer is the same
        raise CheckpointError(f"checkpoint {path} is not a safe checkpoint: it is truncated or damaged "
                              f"({type(error).__name__}); restore it from a good copy or train again") from error
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a {FORMAT} checkpoint: use one written by `vpg train` "
                              "or policy_node")
    if payload.get("sha256") != payload_digest(payload):
        raise CheckpointError(f"checkpoint {path} fails its SHA-256 check: it was modified after saving; "
                              "restore it from a good copy")
    return payload


def load_checkpoint(trainer, path: str | os.PathLike, resume: bool = True) -> dict[str, Any]:
    """Load ``path`` into ``trainer``: weights always; with ``resume`` also the optimiser state,
    iteration count, replay buffer and random state. Raises CheckpointError on a wrong architecture."""
    payload = read_checkpoint(path, trainer.device)
    expected = trainer.config.architecture()
    if payload.get("architecture") != expected:
        raise CheckpointError(f"checkpoint {path} holds a {payload.get('architecture')} network but this policy is "
                              f"{expected}: set network/method/num_rotations to match, or use another checkpoint")
    try:
        trainer.network.load_state_dict(payload["model"], strict=True)
    except (RuntimeError, KeyError, TypeError, AttributeError) as error:
        raise CheckpointError(f"checkpoint {path} does not fit the {expected} network: {error}") from error
    if resume:
        trainer.optimizer.load_state_dict(payload["optimizer"])
        trainer.iteration = int(payload["iteration"])
        trainer.rng.bit_generator.state = payload["rng"]
        if payload.get("replay") is not None:
            trainer.replay = _replay_from_tensors(payload["replay"])
    LOG.info("loaded checkpoint %s (%s, iteration %d)", path, expected, int(payload["iteration"]))
    return payload
