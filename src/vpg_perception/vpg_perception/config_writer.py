"""Write a calibration into a ROS parameter file, changing only the ``camera_pose`` and
``depth_scale`` lines of its ``/**`` section: every comment and every other line stays
byte-identical. The old file is copied to ``<file>.bak`` first, and the new text replaces the file
atomically (a temporary file in the same folder, then ``os.replace``), so a crash never leaves a
half-written config.
"""
from __future__ import annotations

import os
import pathlib
import re
import shutil
from typing import Sequence

import yaml

from .cell_config import SHARED_SECTION

_SECTION = re.compile(r"""^(["']?)/\*\*\1\s*:""")
_TOP_LEVEL = re.compile(r"^[^\s#]")
# Decimal places written: micrometres for x y z, 8 places for the quaternion so that it stays
# unit-norm to ~1e-8 after rounding, 6 for depth_scale. The read-back check compares against these
# same strings, never against the unrounded input rounded again: a second rounding can land on the
# other side of a boundary (0.99904949999 is written 0.99904950, which rounds to 0.999050 at 6
# places while the input rounds to 0.999049).
_POSITION_DIGITS = 6
_QUATERNION_DIGITS = 8
_DEPTH_SCALE_DIGITS = 6


def _pose_strings(camera_pose: Sequence[float]) -> list[str]:
    return ([f"{float(v):.{_POSITION_DIGITS}f}" for v in camera_pose[:3]]
            + [f"{float(v):.{_QUATERNION_DIGITS}f}" for v in camera_pose[3:]])


def _depth_scale_string(depth_scale: float) -> str:
    return f"{float(depth_scale):.{_DEPTH_SCALE_DIGITS}f}"


def _shared_section_span(lines: list[str]) -> tuple[int, int]:
    start = next((i for i, line in enumerate(lines) if _SECTION.match(line)), None)
    if start is None:
        raise ValueError(f"no '{SHARED_SECTION}:' section in the parameter file")
    end = next((i for i in range(start + 1, len(lines)) if _TOP_LEVEL.match(lines[i])), len(lines))
    return start, end


def _find_key(lines: list[str], start: int, end: int, key: str) -> tuple[int, int, str, str] | None:
    """(first line, one past the last line, indentation, trailing comment) of ``key: value``."""
    pattern = re.compile(rf"^(\s+){re.escape(key)}\s*:(.*)$")
    for i in range(start, end):
        match = pattern.match(lines[i].rstrip("\r\n"))
        if not match:
            continue
        indent, rest = match.group(1), match.group(2)
        last = i
        if "[" in rest.split("#")[0] and "]" not in rest.split("#")[0]:  # a flow list over several lines
            last = next((j for j in range(i + 1, end) if "]" in lines[j].split("#")[0]), None)
            if last is None:
                raise ValueError(f"{key}'s list never closes with ']'")
        tail = lines[last].rstrip("\r\n").split("]", 1)[-1] if "[" in rest else rest
        comment = tail[tail.index("#"):] if "#" in tail else ""
        return i, last + 1, indent, comment
    return None


def update_calibration_text(text: str, camera_pose: Sequence[float], depth_scale: float | None = None) -> str:
    """``text`` with the ``/**`` section's camera_pose (x y z qx qy qz qw) and depth_scale replaced.

    A missing depth_scale line is added after camera_pose with the same indentation and a comment.
    Raises ValueError when the section or its camera_pose line is missing, or the result would
    read back differently anywhere but in those two values.
    """
    if len(camera_pose) != 7:
        raise ValueError(f"camera_pose needs 7 numbers (x y z qx qy qz qw), got {len(camera_pose)}")
    newline = "\r\n" if "\r\n" in text else "\n"
    lines = text.splitlines(keepends=True)
    start, end = _shared_section_span(lines)
    pose_at = _find_key(lines, start + 1, end, "camera_pose")
    if pose_at is None:
        raise ValueError(f"the '{SHARED_SECTION}' section has no camera_pose line to replace")
    first, stop, indent, comment = pose_at
    pose_text = "[" + ", ".join(_pose_strings(camera_pose)) + "]"
    replacement = {first: (stop, [f"{indent}camera_pose: {pose_text}{' ' + comment if comment else ''}{newline}"])}
    if depth_scale is not None:
        scale_at = _find_key(lines, start + 1, end, "depth_scale")
        value = _depth_scale_string(depth_scale)
        if scale_at is None:
            replacement[stop] = (stop, [f"{indent}# Depth scale from calibration: true depth = depth_scale x camera depth.{newline}",
                                        f"{indent}depth_scale: {value}{newline}"])
        else:
            s_first, s_stop, s_indent, s_comment = scale_at
            replacement[s_first] = (s_stop, [f"{s_indent}depth_scale: {value}{' ' + s_comment if s_comment else ''}{newline}"])
    out: list[str] = []
    i = 0
    while i <= len(lines):
        if i in replacement:
            skip_to, new_lines = replacement[i]
            out.extend(new_lines)
            if skip_to > i:
                i = skip_to
                continue
        if i < len(lines):
            out.append(lines[i])
        i += 1
    new_text = "".join(out)
    _check_only_calibration_changed(text, new_text, camera_pose, depth_scale)
    return new_text


def _check_only_calibration_changed(old: str, new: str, camera_pose, depth_scale) -> None:
    before, after = yaml.safe_load(old) or {}, yaml.safe_load(new) or {}
    shared = after.get(SHARED_SECTION, {}).get("ros__parameters", {})
    # YAML reads a plain decimal with float(), so what was written reads back exactly.
    if shared.get("camera_pose") != [float(s) for s in _pose_strings(camera_pose)]:
        raise ValueError("the written camera_pose does not read back (unexpected file layout); file left as it was")
    if depth_scale is not None and shared.get("depth_scale") != float(_depth_scale_string(depth_scale)):
        raise ValueError("the written depth_scale does not read back (unexpected file layout); file left as it was")
    for document in (before, after):
        params = document.get(SHARED_SECTION, {}).get("ros__parameters", {})
        params.pop("camera_pose", None)
        params.pop("depth_scale", None)
    if before != after:
        raise ValueError("writing the calibration would change other parameters (unexpected file layout); "
                         "file left as it was")


def write_calibration(path: str | os.PathLike, camera_pose: Sequence[float], depth_scale: float | None = None) -> pathlib.Path:
    """Update ``path`` in place (see ``update_calibration_text``); returns the backup's path."""
    path = pathlib.Path(path)
    text = path.read_bytes().decode("utf-8")
    new_text = update_calibration_text(text, camera_pose, depth_scale)
    backup = path.with_name(path.name + ".bak")
    shutil.copy2(path, backup)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8", newline="") as handle:
            handle.write(new_text)
            handle.flush()
            os.fsync(handle.fileno())
        shutil.copymode(path, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return backup
