# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Real rclpy in the test process: a private context on a test domain, kept on localhost."""

import os
import threading
import time

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)

import rclpy  # noqa: E402 - the environment must be set before rclpy loads the middleware
from rclpy.executors import MultiThreadedExecutor  # noqa: E402

#: Test domains of this folder (the player tests use 41-49, CI exports 61 for the rest).
NODE_TEST_DOMAIN = 63


class Spinner:
    """A context with an executor spinning on a background thread."""

    def __init__(self, domain_id: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def add(self, node):
        """Spin another node."""
        self.executor.add_node(node)
        return node

    def remove(self, node):
        """Stop spinning and destroy a node."""
        self.executor.remove_node(node)
        node.destroy_node()

    def close(self):
        """Shut everything down."""
        self.executor.shutdown(timeout_sec=5)
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=5)


@pytest.fixture(scope='module')
def spinner():
    """One context per test module, shut down at the end."""
    spin = Spinner(NODE_TEST_DOMAIN)
    yield spin
    spin.close()


def wait_for(predicate, timeout: float = 30.0, interval: float = 0.02) -> bool:
    """Poll until predicate() is true; False on timeout."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())


@pytest.fixture
def waiter():
    """Provide the polling helper as a fixture (test modules cannot import conftest)."""
    return wait_for
