"""Helpers for tests that start ROS 2 processes.

Every wait is bounded in time and every process started here is stopped by
its pid (SIGINT, then SIGKILL), so a failing test leaves nothing running.
Also two small converters between rosidl Python messages and plain dicts,
used by the child scripts to pass messages through JSON.
"""

import array
import itertools
import os
import signal
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

TEST_DIR = Path(__file__).resolve().parent

#: the ROS domains the tests use: 100..200 (Fast DDS takes 0..232; 0, the default, and its neighbours stay free)
DOMAINS = range(100, 201)
_domains_taken = itertools.count()


def private_domain() -> int:
    """A ROS_DOMAIN_ID for one graph of this test run, not one another graph of the run is using.

    A killed node's participant can linger in discovery for a while, so every graph gets a domain of its
    own. Under pytest-xdist (``make test`` runs two workers) each worker draws from its own share of
    ``DOMAINS``, in turn; a test run of its own (no xdist) draws from all of them. Where in its share a
    run starts comes from the run's id (xdist) or the pid, so that two test runs on one machine are
    unlikely to meet in one domain.
    """
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    span = max(1, len(DOMAINS) // workers)  # more workers than domains (-n 128): shares of one, reused
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    start = zlib.crc32(run.encode()) if run else os.getpid()
    return DOMAINS[(index * span + (start + next(_domains_taken)) % span) % len(DOMAINS)]


class ChildProcess:
    """A Python child process with stdout and stderr captured to files.

    Files rather than pipes: a chatty child can never block on a full pipe
    while the test waits for it.
    """

    def __init__(self, argv, env, name):
        self.name = name
        self._out = tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace")
        self._err = tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace")
        self.proc = subprocess.Popen(
            argv, env=env, stdin=subprocess.DEVNULL, stdout=self._out, stderr=self._err, cwd=TEST_DIR
        )

    @property
    def pid(self):
        return self.proc.pid

    def wait(self, timeout_s):
        """Wait at most ``timeout_s`` seconds for the child to exit.

        Returns the exit code; on time-out stops the child and raises
        ``TimeoutError`` with its output.
        """
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
            raise TimeoutError(
                f"{self.name} (pid {self.pid}) did not exit within {timeout_s} s\n" + self.describe()
            ) from None

    def stop(self, grace_s=5.0):
        """Stop the child: SIGINT, then SIGKILL after ``grace_s`` seconds."""
        if self.proc.poll() is not None:
            return self.proc.returncode
        try:
            os.kill(self.pid, signal.SIGINT)
            return self.proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            os.kill(self.pid, signal.SIGKILL)
            return self.proc.wait(timeout=grace_s)
        except ProcessLookupError:
            return self.proc.wait(timeout=grace_s)

    def stdout(self):
        self._out.flush()
        self._out.seek(0)
        return self._out.read()

    def stderr(self):
        self._err.flush()
        self._err.seek(0)
        return self._err.read()

    def describe(self):
        """Exit status and captured output, for assertion messages."""
        return (
            f"--- {self.name} (pid {self.pid}) returncode={self.proc.returncode}\n"
            f"--- stdout:\n{self.stdout()}\n--- stderr:\n{self.stderr()}"
        )

    def close(self):
        self.stop()
        self._out.close()
        self._err.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def start_python(script, *args, env, name=None):
    """Start ``python script args...`` with ``env`` (use the ``ros_env`` fixture).

    ``script`` is a path, relative paths relative to the test directory. Use
    the result as a context manager so the child is stopped in every case.
    """
    script = TEST_DIR / script
    argv = [sys.executable, str(script), *map(str, args)]
    return ChildProcess(argv, env=env, name=name or script.stem)


def wait_until(predicate, timeout_s, interval_s=0.05):
    """Poll ``predicate()`` until it is true or ``timeout_s`` has passed.

    Returns the last value of ``predicate()``.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value or time.monotonic() >= deadline:
            return value
        time.sleep(interval_s)


def message_to_dict(msg):
    """Convert a rosidl Python message into nested dicts, lists and scalars."""
    out = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            value = message_to_dict(value)
        elif isinstance(value, (list, tuple, array.array)) or hasattr(value, "tolist"):
            value = [
                message_to_dict(v) if hasattr(v, "get_fields_and_field_types") else v
                for v in (value.tolist() if hasattr(value, "tolist") else value)
            ]
        out[name] = value
    return out


def fill_message(msg, values):
    """Set the fields of a rosidl Python message from nested dicts; returns it.

    Nested messages are filled in place; arrays of primitives take lists.
    Unknown field names raise ``KeyError``.
    """
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        if name not in fields:
            raise KeyError(f"{type(msg).__name__} has no field {name!r}")
        if isinstance(value, dict):
            fill_message(getattr(msg, name), value)
        else:
            setattr(msg, name, value)
    return msg
