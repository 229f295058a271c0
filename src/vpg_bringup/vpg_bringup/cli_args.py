"""Argument checks shared by the ``vpg`` commands: a bad value is an argparse error (exit 2, with
the option named) before anything starts, never an empty report with exit 0."""
from __future__ import annotations

import argparse
import math
import pathlib


def _number(kind, text: str, minimum, inclusive: bool, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    if value < minimum or (not inclusive and value == minimum):
        raise argparse.ArgumentTypeError(f"{text} must be {what}")
    return value


def positive_int(text: str) -> int:
    return _number(int, text, 1, True, "at least 1")


def non_negative_int(text: str) -> int:
    return _number(int, text, 0, True, "0 or more")


def positive_float(text: str) -> float:
    return _number(float, text, 0.0, False, "greater than 0")


def fraction(text: str) -> float:
    value = _number(float, text, 0.0, False, "between 0 and 1 (exclusive)")
    if value >= 1.0:
        raise argparse.ArgumentTypeError(f"{text} must be between 0 and 1 (exclusive)")
    return value


def bag_files(paths: list[pathlib.Path]) -> list[pathlib.Path]:
    """The .mcap files named, a folder standing for the bags in it; FileNotFoundError names what is missing."""
    files: list[pathlib.Path] = []
    for path in paths:
        if path.is_dir():
            found = sorted(path.glob("*.mcap"))
            if not found:
                raise FileNotFoundError(f"{path} is a folder with no .mcap bags in it")
            files += found
        elif path.is_file():
            files.append(path)
        else:
            raise FileNotFoundError(f"bag {path} does not exist")
    return files
