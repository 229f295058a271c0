"""What policy_node does, without ROS: keep recent heightmaps by stamp, choose actions on the
latest one, rebuild training samples from the stamps a Transition message carries, learn, save
and reset weights. Thread-safe: the node serves requests on one thread and trains on another, so
every use of the network holds ``self.lock``; the heightmap stores have a lock of their own, so
that a heightmap arriving is never held behind a decision or a training step.

One learner may serve several cells (``vpg launch sim --cells N``): each cell's heightmaps are kept
apart (``cell``, "" for a graph of one cell), the network and the replay are shared, and every
sample remembers its cell and the weights version (the training iteration) that chose it.
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import pathlib
import threading
import time
from typing import Iterable, Optional, Sequence

import numpy as np

from vpg_perception.task import Primitive

from .action_selection import object_mask, select_action, top_layer_mask
from .grasp_check import JawGeometry
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .config import PolicyConfig
from .networks import build_network
from .records import ActionChoice, Transition, TrainStepResult
from .trainer import Trainer

LOG = logging.getLogger(__name__)
LATEST_CHECKPOINT = "latest.pt"
# Decision heightmaps kept per cell for the transitions that come back after their primitive.
DECISIONS_KEPT = 8
# Frames held per cell for Transitions queued to the learner (350 kB each): the queue holds 32.
HELD_KEPT = 64


class PolicyUnavailable(RuntimeError):
    """No action can be chosen now (no heightmap, a stale one, or an invalid request)."""


@dataclasses.dataclass(frozen=True)
class StoredHeightmap:
    """A heightmap as received: arrays, its grid and the steady-clock time it arrived (s)."""

    stamp_ns: int
    color: np.ndarray
    height: np.ndarray
    workspace: object
    resolution_m: float
    received_s: float


@dataclasses.dataclass(frozen=True)
class Decision:
    choice: ActionChoice
    q_maps: dict[int, np.ndarray]
    heightmap: StoredHeightmap
    inference_ms: float
    weights_version: int = 0  # the training iteration of the weights that chose it


class CellHeightmaps:
    """One cell's recent heightmaps by stamp (a ring of ``buffer_size``), and those of its last few
    decisions with the weights version that decided on each."""

    def __init__(self, buffer_size: int):
        self.buffer_size = buffer_size
        self.recent: "collections.OrderedDict[int, StoredHeightmap]" = collections.OrderedDict()
        # Kept past the ring: a primitive takes seconds, so by the time its Transition (whose before
        # stamp is the decision's heightmap) comes back, a camera at 10 Hz has pushed that heightmap
        # out of a 16-frame ring.
        self.decided: "collections.OrderedDict[int, tuple[StoredHeightmap, int]]" = collections.OrderedDict()
        # Frames that Transitions waiting in the learner's queue name, with how many name each, kept
        # until they are rebuilt: a training step (seconds on a loaded 2-core machine, more with a
        # checkpoint) let the camera push an "after" frame out of the ring before the learner came to it.
        self.held: "collections.OrderedDict[int, list]" = collections.OrderedDict()

    def add(self, stored: StoredHeightmap) -> None:
        self.recent.pop(stored.stamp_ns, None)
        self.recent[stored.stamp_ns] = stored
        while len(self.recent) > self.buffer_size:
            self.recent.popitem(last=False)
        if stored.stamp_ns in self.held and self.held[stored.stamp_ns][0] is None:
            self.held[stored.stamp_ns][0] = stored

    def hold(self, stamps: Iterable[int]) -> None:
        """Keep the frames ``stamps`` (those here now, and those still to come) until ``release``."""
        for stamp in set(map(int, stamps)) - {0}:
            entry = self.held.setdefault(stamp, [self.find(stamp), 0])
            entry[1] += 1
            self.held.move_to_end(stamp)
        while len(self.held) > HELD_KEPT:
            self.held.popitem(last=False)

    def release(self, stamps: Iterable[int]) -> None:
        for stamp in set(map(int, stamps)) - {0}:
            entry = self.held.get(stamp)
            if entry is not None:
                entry[1] -= 1
                if entry[1] <= 0:
                    del self.held[stamp]

    def latest(self) -> Optional[StoredHeightmap]:
        return next(reversed(self.recent.values()), None)

    def remember_decision(self, heightmap: StoredHeightmap, weights_version: int) -> None:
        self.decided.pop(heightmap.stamp_ns, None)
        self.decided[heightmap.stamp_ns] = (heightmap, weights_version)
        while len(self.decided) > DECISIONS_KEPT:
            self.decided.popitem(last=False)

    def find(self, stamp_ns: int) -> Optional[StoredHeightmap]:
        found = self.recent.get(int(stamp_ns))
        if found is None and int(stamp_ns) in self.held:
            found = self.held[int(stamp_ns)][0]
        if found is None and int(stamp_ns) in self.decided:
            found = self.decided[int(stamp_ns)][0]
        return found

    def version_of_decision(self, stamp_ns: int) -> int:
        """The weights version that decided on heightmap ``stamp_ns``; -1 when unknown (a decision
        made elsewhere, or too long ago)."""
        return self.decided[int(stamp_ns)][1] if int(stamp_ns) in self.decided else -1




def reset_refusal(cells: Sequence[str], training: bool) -> str | None:
    """Why a ``/vpg/reset_weights`` call must be refused, or None. A learner that trains for several
    cells holds all their learning in one network: one cell's reset would throw away every cell's."""
    served = [c for c in cells if c]
    if training and len(served) > 1:
        return (f"refused: this learner trains one network for {len(served)} cells ({', '.join(served)}); a reset from "
                "one cell would discard what every cell has taught it. Reset weights only on a learner that is not "
                "training (training: false), or restart it without resume")
    return None


class PolicyCore:
    def __init__(self, config: PolicyConfig, heightmap_size_px: int = 224, buffer_size: int = 16,
                 weights_path: str = "", checkpoint_dir: str = "", resume: bool = False):
        # Checked even when resuming from latest.pt: /vpg/reset_weights goes back to weights_path.
        if weights_path and not pathlib.Path(weights_path).is_file():
            kind = "is a directory, not a checkpoint file" if pathlib.Path(weights_path).is_dir() else "does not exist"
            raise CheckpointError(f"weights {weights_path} {kind}: name an existing checkpoint, or '' for the "
                                  "seeded initial weights")
        self.config = config
        self.size = heightmap_size_px
        self.trainer = Trainer(config, heightmap_size_px=heightmap_size_px)
        self.lock = threading.Lock()
        # The stores' own lock: with the camera at 10 Hz, a heightmap callback that waited behind a
        # decision and a training step (0.7 s on a loaded 2-core machine) lost the frame a Transition
        # names as "after" to newer ones (3 of 4 transitions of a 2-cell run dropped).
        self.store_lock = threading.Lock()
        # Notified on each new heightmap: a Transition can arrive before its "after" heightmap
        # (two topics, no order between them).
        self.heightmap_arrived = threading.Condition(self.store_lock)
        self.buffer_size = max(2, buffer_size)
        self.cells: dict[str, CellHeightmaps] = {}
        self.weights_path = weights_path
        self.checkpoint_dir = pathlib.Path(checkpoint_dir) if checkpoint_dir else None
        self.rng = np.random.default_rng(config.seed + 1)
        latest = self.checkpoint_dir / LATEST_CHECKPOINT if self.checkpoint_dir else None
        if resume and latest is not None and latest.is_file():
            load_checkpoint(self.trainer, latest, resume=True)
        elif weights_path:
            load_checkpoint(self.trainer, weights_path, resume=False)

    @property
    def jaw(self) -> Optional[JawGeometry]:
        """The jaw geometry of the single-object grasp check, None when it is off."""
        c = self.config
        if not c.single_object_grasps:
            return None
        return JawGeometry(c.jaw_opening_m, c.jaw_pad_width_m, c.jaw_grasp_depth_m,
                           colour_tolerance=c.jaw_colour_tolerance)

    def _cell(self, cell: str) -> CellHeightmaps:
        """The store of ``cell`` (call with ``self.store_lock`` held)."""
        store = self.cells.get(cell)
        if store is None:
            store = self.cells[cell] = CellHeightmaps(self.buffer_size)
        return store

    def add_heightmap(self, stamp_ns: int, color: np.ndarray, height: np.ndarray, workspace, resolution_m: float,
                      received_s: Optional[float] = None, cell: str = "") -> None:
        """Keep a heightmap (HxWx3 uint8, HxW float32 m) of ``cell``; raises ValueError for a wrong size."""
        if color.shape != (self.size, self.size, 3) or height.shape != (self.size, self.size):
            raise ValueError(f"policy expects {self.size}x{self.size} heightmaps, got colour {color.shape} and "
                             f"height {height.shape}")
        if not np.all(np.isfinite(height)):
            height = np.nan_to_num(height, nan=0.0, posinf=0.0, neginf=0.0)
        stored = StoredHeightmap(int(stamp_ns), color, height.astype(np.float32, copy=False), workspace,
                                 float(resolution_m), time.monotonic() if received_s is None else received_s)
        with self.store_lock:
            self._cell(cell).add(stored)
            self.heightmap_arrived.notify_all()

    def latest(self, cell: str = "") -> Optional[StoredHeightmap]:
        with self.store_lock:
            return self._cell(cell).latest()

    def decide(self, explore: bool, allowed: Iterable[int], max_age_s: float, cell: str = "") -> Decision:
        """Choose an action on ``cell``'s latest heightmap; raises PolicyUnavailable with the reason."""
        allowed = [int(p) for p in allowed]
        bad = [p for p in allowed if p not in (0, 1)]
        if bad:
            raise PolicyUnavailable(f"allowed_primitives may hold only 0 (PUSH) and 1 (GRASP), got {bad}")
        if allowed and not set(allowed) & set(self.config.primitives):
            raise PolicyUnavailable(f"method {self.config.method} has no network for primitives {allowed}")
        heightmap = self.latest(cell)
        where = f"/{cell}/vpg/heightmap" if cell else "/vpg/heightmap"
        if heightmap is None:
            raise PolicyUnavailable(f"no heightmap received yet on {where}")
        age_s = time.monotonic() - heightmap.received_s
        if max_age_s > 0 and age_s > max_age_s:
            raise PolicyUnavailable(f"latest heightmap on {where} is {age_s:.1f} s old (max_heightmap_age_s "
                                    f"{max_age_s}); is heightmap_node running?")
        mask = None
        if self.config.use_object_mask:
            dilation_px = int(round(self.config.mask_dilation_m / heightmap.resolution_m))
            mask = object_mask(heightmap.height, self.config.mask_height_m, dilation_px)
        primitive_masks = {}
        if self.config.grasp_top_layer_m > 0:
            primitive_masks[Primitive.GRASP] = top_layer_mask(heightmap.height, self.config.grasp_top_layer_m)
        with self.lock:
            start = time.perf_counter()
            q_maps = self.trainer.predict(heightmap.color, heightmap.height)
            inference_ms = (time.perf_counter() - start) * 1000.0
            epsilon = self.config.explore_probability(self.trainer.iteration) if explore else 0.0
            choice = select_action(q_maps, heightmap.height, heightmap.workspace, heightmap.resolution_m,
                                   allowed, epsilon, self.rng, mask, primitive_masks, self.jaw,
                                   color_hm=heightmap.color)
            version = self.trainer.iteration
        with self.store_lock:
            self._cell(cell).remember_decision(heightmap, version)
        return Decision(choice, q_maps, heightmap, inference_ms, version)

    def hold_for_transition(self, before_ns: int, after_ns: int, decided_on_ns: int = 0, cell: str = "") -> None:
        """A Transition naming these frames has come and waits for ``transition_from_stamps``: keep
        them (and the after frame when it arrives) however far the camera runs on meanwhile."""
        with self.store_lock:
            self._cell(cell).hold((before_ns, after_ns, decided_on_ns))

    def release_transition(self, before_ns: int, after_ns: int, decided_on_ns: int = 0, cell: str = "") -> None:
        with self.store_lock:
            self._cell(cell).release((before_ns, after_ns, decided_on_ns))

    def transition_from_stamps(self, before_ns: int, after_ns: int, primitive: int, row: int, col: int,
                               rotation: int, reward: float, grasp_success: bool,
                               change_detected: bool, wait_s: float = 0.0, cell: str = "",
                               decided_on_ns: int = 0) -> Transition:
        """Rebuild a training sample of ``cell`` from buffered heightmaps, waiting up to ``wait_s`` for
        one that has not arrived yet; raises KeyError naming a missing stamp. The sample carries its
        cell and the weights version that decided on its before heightmap (-1 when not known here).

        ``decided_on_ns``: the heightmap the action was chosen on (Action.heightmap_stamp). When the
        executor missed that frame it sends its own latest as "before", which this ring has long
        dropped once the transition comes, seconds later; the decision's heightmap shows the same
        scene (nothing moves between a decision and its motion), so it stands in."""
        deadline = time.monotonic() + wait_s
        named = (before_ns, after_ns, decided_on_ns)
        with self.heightmap_arrived:
            while True:
                store = self._cell(cell)
                before, after = store.find(before_ns), store.find(after_ns)
                if before is None and decided_on_ns > 0 and store.version_of_decision(decided_on_ns) >= 0:
                    before_ns, before = int(decided_on_ns), store.find(decided_on_ns)
                remaining = deadline - time.monotonic()
                if (before is not None and after is not None) or remaining <= 0:
                    break
                self.heightmap_arrived.wait(timeout=min(remaining, 0.1))
            version = store.version_of_decision(before_ns)
            store.release(named)
        for name, stamp, found in (("before", before_ns, before), ("after", after_ns, after)):
            if found is None:
                raise KeyError(f"no buffered heightmap{f' of {cell}' if cell else ''} with the {name} stamp {stamp} "
                               f"ns (buffer holds the last {self.buffer_size} and those of the last "
                               f"{DECISIONS_KEPT} decisions); the transition is dropped")
        transition = Transition(before.color, before.height, int(primitive), int(row), int(col), int(rotation),
                                float(reward), bool(grasp_success), bool(change_detected), after.color, after.height,
                                cell=cell, weights_version=version)
        transition.validate(self.config.num_rotations)
        return transition

    def train(self, transition: Transition) -> TrainStepResult:
        with self.lock:
            return self.trainer.train_step(transition)

    def test_learn(self, transition: Transition) -> TrainStepResult:
        """Testing with online learning (``Trainer.test_step``): the executed sample only."""
        with self.lock:
            return self.trainer.test_step(transition)

    @property
    def iteration(self) -> int:
        return self.trainer.iteration

    def save(self) -> pathlib.Path:
        if self.checkpoint_dir is None:
            raise CheckpointError("no checkpoint_dir set: nowhere to save")
        with self.lock:
            return save_checkpoint(self.trainer, self.checkpoint_dir / LATEST_CHECKPOINT)

    def reset_weights(self) -> str:
        """Back to ``weights_path`` (weights, optimiser, iteration and replay as saved), or to the
        seeded initial weights when none is set. Returns what was done."""
        with self.lock:
            if self.weights_path:
                load_checkpoint(self.trainer, self.weights_path, resume=True)
                return f"weights reset to {self.weights_path} (iteration {self.trainer.iteration})"
            self.trainer = Trainer(self.config, build_network(self.config, self.size), self.size)
            return f"no weights path set: weights reset to the seeded initial {self.config.architecture()} network"
