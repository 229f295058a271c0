"""An rclpy ActionClient without the lost-response race of rclpy 7.1 (ros2/rclpy#1123).

With a multi-threaded executor spinning, a server's response can be taken and handled between
``send_goal_request`` and the moment ``send_goal_async`` records its sequence number: rclpy then
logs "Ignoring unexpected goal response" and the future never completes (seen in
``python -m vpg_bringup.graph.fuzz``: a request every few hundred waited out its time-out). Here a
lock covers both the send-and-record of each request and the taking of responses, which is what
the upstream fix (ros2/rclpy#1308) does.
"""
from __future__ import annotations

import threading

from rclpy.action import ActionClient


class LockedActionClient(ActionClient):
    def __init__(self, *args, **kwargs):
        self._request_lock = threading.RLock()
        super().__init__(*args, **kwargs)

    def send_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super().send_goal_async(*args, **kwargs)

    def _cancel_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super()._cancel_goal_async(*args, **kwargs)

    def _get_result_async(self, *args, **kwargs):
        with self._request_lock:
            return super()._get_result_async(*args, **kwargs)

    def take_data(self):
        with self._request_lock:
            return super().take_data()
