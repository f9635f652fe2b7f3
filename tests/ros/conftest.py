"""Fixtures of the ROS tests: a real ``roscore`` in the test's sandbox, and the processes around it.

The ``roscore`` listens on a free port, with its home and logs in a temporary folder, so a test run
never meets a master already on the machine (or another run's).  Every ROS 1 node of a test runs in
its own process (``flowears run``, rosbag, the helpers of ``ros1_helpers.py``): rospy keeps threads
for good once a node starts, and the scheduler does not fork stages of a process that has threads.
Without ROS 1 the ROS 1 tests skip with the reason, or fail with ``FLOWEARS_REQUIRE_ROS=1`` (CI).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from ros1_helpers import free_port, master_up, require_ros1


@pytest.fixture(scope="session")
def roscore(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """A running ``roscore``; yields the environment of the processes that use it.

    ``ROS_MASTER_URI`` on a free port of 127.0.0.1, ``ROS_IP`` 127.0.0.1, ``ROS_HOME`` and ``ROS_LOG_DIR``
    in a temporary folder.
    """
    require_ros1()
    home = tmp_path_factory.mktemp("ros_home")
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    env = {**os.environ, "ROS_MASTER_URI": uri, "ROS_IP": "127.0.0.1", "ROS_HOME": str(home),
           "ROS_LOG_DIR": str(home / "log")}
    env.pop("ROS_HOSTNAME", None)
    log = (home / "roscore.log").open("w")
    proc = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    deadline = time.monotonic() + 30
    while not master_up(uri):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"roscore did not start on port {port}: {(home / 'roscore.log').read_text()[-2000:]}")
        time.sleep(0.1)
    try:
        yield env
    finally:
        os.killpg(proc.pid, signal.SIGINT)   # roscore's own group: rosmaster and rosout with it
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


@pytest.fixture(scope="session")
def short_input(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 282 hops (3.008 s) of the demo recording (8 channels, 48 kHz), as a float WAV."""
    import soundfile as sf

    from flowears.sim import demo_input

    x, rate = sf.read(str(demo_input()), dtype="float32")
    path = tmp_path_factory.mktemp("ros_input") / "short.wav"
    sf.write(str(path), x[:512 * 282], rate, subtype="FLOAT")
    return path
