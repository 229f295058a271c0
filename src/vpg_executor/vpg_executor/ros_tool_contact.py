"""The executor's client of the UR driver's tool_contact_controller
(``/tool_contact_controller/detect_tool_contact``, ur_msgs/action/ToolContact): the robot's own
contact stop, armed for every grasp descent (``tool_contact: true``).

The executor's force guard reads the wrench over DDS, so a loaded PC makes it react late. With a
tool-contact goal running, the controller stops the arm in the control cycle of the contact, and
the guard only has to send the arm back to where it was free. A descent is refused (nothing moves)
when the goal cannot be armed: the server is not offered, it rejects the goal, or it does not
answer in time.
"""
from __future__ import annotations

import time

from action_msgs.msg import GoalStatus
from ur_msgs.action import ToolContact
from vpg_perception.ros_names import in_cell

from .motion import MotionError
from .ros_action_client import LockedActionClient

TOOL_CONTACT_ACTION = "/tool_contact_controller/detect_tool_contact"
# How long arming waits for the goal's answer (wall s); a descent waits this long at most before it
# starts or is refused.
ARM_ANSWER_S = 5.0


class ArmedToolContact:
    """A running tool-contact goal."""

    def __init__(self, handle):
        self._handle = handle
        self._result = handle.get_result_async()

    def detected(self) -> bool:
        """The controller stopped the arm on contact (the goal succeeded)."""
        if not self._result.done():
            return False
        response = self._result.result()
        return (response is not None and response.status == GoalStatus.STATUS_SUCCEEDED
                and response.result.result == ToolContact.Result.SUCCESS)

    def disarm(self) -> None:
        """Cancel the goal unless it has ended (no wait: the next motion need not stop on contact)."""
        if not self._result.done():
            self._handle.cancel_goal_async()


class ToolContactClient:
    def __init__(self, node, callback_group, action: str = TOOL_CONTACT_ACTION):
        self.action = action
        self._client = LockedActionClient(node, ToolContact, in_cell(action), callback_group=callback_group)

    def arm(self, label: str) -> ArmedToolContact:
        """A running goal, or MotionError saying why none could be had (nothing was moved)."""
        if not self._client.server_is_ready():
            raise MotionError(f"{label}: {self.action} is not offered (activate the UR driver's tool_contact_controller, "
                              "or set tool_contact: false to rely on the executor's force guard alone); nothing was sent")
        future = self._client.send_goal_async(ToolContact.Goal())
        deadline = time.monotonic() + ARM_ANSWER_S
        while not future.done():
            if time.monotonic() > deadline:
                future.add_done_callback(_cancel_if_accepted)
                raise MotionError(f"{label}: {self.action} did not answer the goal within {ARM_ANSWER_S:g} s; "
                                  "nothing was sent")
            time.sleep(0.002)
        handle = future.result()
        if handle is None or not handle.accepted:
            raise MotionError(f"{label}: {self.action} rejected the goal (is the robot program running?); nothing was sent")
        return ArmedToolContact(handle)


def _cancel_if_accepted(future) -> None:
    # A late answer: the goal must not stay armed for the motions after.
    handle = future.result()
    if handle is not None and handle.accepted:
        handle.cancel_goal_async()
