"""Fixtures of the ROS tests: a real ``roscore`` in the test's sandbox, and the processes around it.

The ``roscore`` listens on a free port, with its home and logs in a temporary folder, so a test run
never meets a master already on the machine (or another run's).  Every ROS 1 node of a test runs in
its own process (``flowears run``, rosbag, the helpers of ``ros1_helpers.py``): rospy keeps threads
for good once a node starts, and the scheduler does not fork stages of a process that has threads.
Without ROS 1 the ROS 1 tests skip with the reason, or fail with ``FLOWEARS_REQUIRE_ROS=1`` (CI).

Some ROS 2 tests do run a DDS participant in the test process (a flowears bus on one side, the other
side in another process): Cyclone DDS's threads are native, unseen by ``threading``, and go when the
process's last participant is deleted; the bus's own receiving thread ends when the bus closes.  So that
no test leaves a thread behind for the rest of the session (the later tests' pipeline stages would then
silently run in one process), :func:`nothing_left_running` fails a test that does, after killing the DDS
peer processes it did not stop.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from ros1_helpers import free_port, master_up, require_ros1
from test_ros2_support import Peer

#: The names of Cyclone DDS's own threads (/proc/self/task/*/comm) while a participant exists.
CYCLONE_THREADS = ("gc", "tev", "lease")
CYCLONE_THREAD_PREFIXES = ("dq.", "recv", "xmit.")


def _cyclone_threads() -> list[str]:
    """The process's Cyclone DDS threads, by name (Linux; none elsewhere)."""
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return []
    names = []
    for task in tasks:
        try:
            name = Path(f"/proc/self/task/{task}/comm").read_text().strip()
        except OSError:
            continue   # ended meanwhile
        if name in CYCLONE_THREADS or name.startswith(CYCLONE_THREAD_PREFIXES):
            names.append(name)
    return sorted(names)


@pytest.fixture(autouse=True)
def nothing_left_running() -> Iterator[None]:
    """Fail a test that leaves a Python thread or Cyclone DDS's threads running in the test process."""
    threads, dds = set(threading.enumerate()), _cyclone_threads()
    yield
    killed = Peer.kill_all()
    deadline = time.monotonic() + 5.0   # a thread that was told to end may take a moment
    while True:
        left = [t for t in threading.enumerate() if t not in threads and t.is_alive()]
        left_dds = [name for name in _cyclone_threads() if name not in dds]
        if not (left or left_dds) or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not left, f"the test left threads running: {left}"
    assert not left_dds, f"the test left a DDS participant open (Cyclone DDS threads {left_dds})"
    assert not killed, f"the test left {killed} DDS peer process(es) running (killed now)"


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
