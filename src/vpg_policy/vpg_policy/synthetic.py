"""A tiny synthetic grasping task (one block on an empty table) for learning tests and the bench:
it needs no simulator, so "does the trainer learn to grasp where the block is" runs in a minute."""
from __future__ import annotations

import numpy as np

from vpg_perception.task import Primitive

from .records import ActionChoice, Transition

SIZE = 224
BLOCK_PX = 20          # 4 cm at 2 mm cells
BLOCK_HEIGHT_M = 0.04
TABLE_RGB = (90, 90, 100)
BLOCK_RGB = (200, 60, 40)


def empty_scene(size: int = SIZE) -> tuple[np.ndarray, np.ndarray]:
    """(HxWx3 uint8 colour, HxW float32 height m) of a clear table."""
    color = np.empty((size, size, 3), np.uint8)
    color[:] = TABLE_RGB
    return color, np.zeros((size, size), np.float32)


DECOY_RGB = (250, 250, 250)


def block_scene(rng: np.random.Generator, margin_px: int = 40, size: int = SIZE, decoy: bool = False):
    """Colour, height and the block's (row, col) centre, the block placed at random. ``decoy``
    adds a bright flat patch of table (no height) elsewhere: a contrast an untrained net is drawn
    to, so that grasping the block must be learned from height."""
    color, height = empty_scene(size)
    half = BLOCK_PX // 2
    r, c = (int(v) for v in rng.integers(margin_px, size - margin_px, size=2))
    if decoy:
        while True:
            dr, dc = (int(v) for v in rng.integers(margin_px, size - margin_px, size=2))
            if max(abs(dr - r), abs(dc - c)) > 2 * BLOCK_PX:
                break
        color[dr - half:dr + half, dc - half:dc + half] = DECOY_RGB
    color[r - half:r + half, c - half:c + half] = BLOCK_RGB
    height[r - half:r + half, c - half:c + half] = BLOCK_HEIGHT_M
    return color, height, (r, c)


def grasp_succeeds(centre: tuple[int, int], row: int, col: int, tolerance_px: int = BLOCK_PX // 2 - 2) -> bool:
    """A grasp succeeds when its centre lies on the block (a square block fits the jaws at any yaw)."""
    return abs(row - centre[0]) <= tolerance_px and abs(col - centre[1]) <= tolerance_px


def grasp_transition(color: np.ndarray, height: np.ndarray, centre: tuple[int, int],
                     choice: ActionChoice) -> tuple[Transition, bool]:
    """The outcome of grasping at ``choice``: the block is gone after a success, untouched otherwise."""
    success = grasp_succeeds(centre, choice.row, choice.col)
    next_color, next_height = empty_scene(color.shape[0]) if success else (color, height)
    return Transition(color, height, Primitive.GRASP, choice.row, choice.col, choice.rotation, 1.0 if success else 0.0,
                      success, success, next_color, next_height), success


def grasp_learning_run(trainer, steps: int, workspace, resolution_m: float, seed: int = 0,
                       mask_probability: float = 0.0, eval_every: int = 0, eval_scenes: int = 20,
                       decoy: bool = False, eval_mask: bool = False):
    """Train ``trainer`` on greedy grasps for ``steps`` steps (a new scene after a success or 5
    tries). Each step acts with the object mask with probability ``mask_probability`` (0 = the
    plain greedy policy, 1 = always masked). Returns [(step, greedy success rate on
    ``eval_scenes`` fresh scenes, masked when ``eval_mask``)] every ``eval_every`` steps and at
    the end (or [(0, rate)] for ``steps`` = 0)."""
    from .action_selection import object_mask, select_action

    dilation_px = int(round(trainer.config.mask_dilation_m / resolution_m))

    def choose(color, height, masked):
        mask = object_mask(height, trainer.config.mask_height_m, dilation_px) if masked else None
        return select_action(trainer.predict(color, height), height, workspace, resolution_m, [Primitive.GRASP], mask=mask)

    def evaluate():
        rng = np.random.default_rng(10_000 + seed)
        wins = 0
        for _ in range(eval_scenes):
            color, height, centre = block_scene(rng, decoy=decoy)
            choice = choose(color, height, eval_mask)
            wins += grasp_succeeds(centre, choice.row, choice.col)
        return wins / eval_scenes

    rng = np.random.default_rng(seed)
    curve = [] if steps else [(0, evaluate())]
    color, height, centre = block_scene(rng, decoy=decoy)
    tries = 0
    for step in range(1, steps + 1):
        choice = choose(color, height, rng.uniform() < mask_probability)
        transition, success = grasp_transition(color, height, centre, choice)
        trainer.train_step(transition)
        tries += 1
        if success or tries >= 5:
            color, height, centre = block_scene(rng, decoy=decoy)
            tries = 0
        if (eval_every and step % eval_every == 0) or step == steps:
            curve.append((step, evaluate()))
    return curve
