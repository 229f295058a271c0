"""A headless PyBullet client that keeps stdout clean.

PyBullet's C code prints ``argv[0]=`` on stdout when it connects. Scripts read stdout: ``vpg
evaluate --json`` promises one JSON object there, so the line goes to stderr instead.
"""
from __future__ import annotations

import ctypes
import os
import sys

import pybullet
from pybullet_utils import bullet_client

_libc = ctypes.CDLL(None)


def direct_client() -> bullet_client.BulletClient:
    """A ``pybullet.DIRECT`` client; whatever connecting prints on stdout goes to stderr."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    finally:
        # C stdio buffers a pipe's output: flush it while fd 1 is still stderr.
        _libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
