"""The task's vocabulary, defined once for every package: the two primitives and their rewards.

It lives in vpg_perception because that is the package every other one already depends on (next
to the one cell geometry, ``cell_config``); it has no dependencies of its own. The numbers of
``Primitive`` are those of vpg_interfaces/Action (PUSH=0, GRASP=1), so a message field converts
with ``Primitive(msg.primitive)``.
"""
from __future__ import annotations

import enum


class Primitive(enum.IntEnum):
    PUSH = 0
    GRASP = 1

    @property
    def label(self) -> str:
        """Lower-case name for logs and reports ("push", "grasp")."""
        return self.name.lower()

    @classmethod
    def parse(cls, value) -> "Primitive":
        """From an int (a message field) or a name ("push", "GRASP"); ValueError names the choices."""
        if isinstance(value, str):
            try:
                return cls[value.strip().upper()]
            except KeyError:
                raise ValueError(f"unknown primitive {value!r}: expected 'push' or 'grasp'") from None
        try:
            return cls(int(value))
        except (TypeError, ValueError):
            raise ValueError(f"unknown primitive {value!r}: expected {cls.PUSH.value} (push) or "
                             f"{cls.GRASP.value} (grasp)") from None


# The paper's rewards: a grasp that holds something, a push that changed the scene.
GRASP_REWARD = 1.0
PUSH_REWARD = 0.5


def reward(primitive, grasp_success: bool, change_detected: bool) -> float:
    """1.0 for a successful grasp, 0.5 for a push that changed the scene, else 0.0."""
    if Primitive.parse(primitive) == Primitive.GRASP:
        return GRASP_REWARD if grasp_success else 0.0
    return PUSH_REWARD if change_detected else 0.0


__all__ = ["Primitive", "GRASP_REWARD", "PUSH_REWARD", "reward"]
