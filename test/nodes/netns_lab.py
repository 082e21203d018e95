"""Three "machines" on one host for the multi-host graph tests: network namespaces joined by one bridge.

    lab = NetnsLab.create()      # needs root and `ip netns`; NetnsError (with the reason) otherwise
    try:
        child = lab.run("a", argv, env=...)   # a process inside machine a
    finally:
        lab.destroy()            # every process in the namespaces killed by pid, the namespaces removed

Layout: machines ``a``, ``b``, ``c`` are the namespaces ``<prefix>a`` ... with loopback up and one veth each
(``<prefix>a`` inside, IPv6 off) holding 198.18.0.1/24, .2, .3 (the benchmarking range: never routed); the
veths' other ends are ports of a bridge in a fourth namespace, ``<prefix>s``. Nothing is added to the root
namespace (the veths are created in the switch namespace and moved), and no namespace has a route beyond
198.18.0.0/24, so nothing sent inside can leave. ``<prefix>`` is ``mc<pid % 10**6>x`` plus a counter, unique
per test process and lab, so concurrent runs do not collide.
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import signal
import subprocess
import time

from rosutil import ChildProcess

MACHINES = ("a", "b", "c")
ADDRESSES = {"a": "198.18.0.1", "b": "198.18.0.2", "c": "198.18.0.3"}
_counter = itertools.count()


class NetnsError(RuntimeError):
    """The namespaces cannot be made here (not root, no `ip netns`)."""


def _ip(*args, check=True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30, check=check)


def requirement() -> str | None:
    """Why network namespaces cannot be made on this machine, or None if they can."""
    if shutil.which("ip") is None:
        return "the `ip` command (iproute2) is not installed"
    if os.geteuid() != 0:
        return f"creating network namespaces needs root (running as uid {os.geteuid()})"
    return None


class NetnsLab:
    def __init__(self, prefix: str):
        self.prefix = prefix
        self.children: list[ChildProcess] = []
        self.made: list[str] = []

    def ns(self, machine: str) -> str:
        return f"{self.prefix}{machine}"

    def veth(self, machine: str) -> str:
        return f"{self.prefix}{machine}"

    @classmethod
    def create(cls) -> NetnsLab:
        why = requirement()
        if why:
            raise NetnsError(why)
        lab = cls(f"mc{os.getpid() % 10**6}x{next(_counter)}")
        try:
            lab._build()
        except BaseException:
            lab.destroy()
            raise
        return lab

    def _add_ns(self, name: str) -> None:
        r = _ip("netns", "add", name, check=False)
        if r.returncode != 0:
            raise NetnsError(f"`ip netns add {name}` failed: {r.stderr.strip()}")
        self.made.append(name)

    def _build(self) -> None:
        sw = self.ns("s")
        self._add_ns(sw)
        _ip("-n", sw, "link", "add", "br0", "type", "bridge")
        _ip("-n", sw, "link", "set", "br0", "up")
        for m in MACHINES:
            ns, veth = self.ns(m), self.veth(m)
            self._add_ns(ns)
            # both ends made inside the switch's namespace, one moved to the machine: the root namespace never
            # holds an interface of the lab
            _ip("-n", sw, "link", "add", veth, "type", "veth", "peer", "name", f"{veth}p")
            _ip("-n", sw, "link", "set", veth, "netns", ns)
            _ip("-n", sw, "link", "set", f"{veth}p", "master", "br0", "up")
            subprocess.run(
                ["ip", "netns", "exec", ns, "sh", "-c", "echo 1 > /proc/sys/net/ipv6/conf/all/disable_ipv6"],
                capture_output=True,
                timeout=30,
            )
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "addr", "add", f"{ADDRESSES[m]}/24", "dev", veth)
            _ip("-n", ns, "link", "set", veth, "up")

    # --- processes -------------------------------------------------------------------------------------------

    def run(self, machine: str, argv, env: dict, name: str) -> ChildProcess:
        """Start ``argv`` inside ``machine``'s namespace (``ip netns exec`` execs it: the child's pid is its)."""
        child = ChildProcess(["ip", "netns", "exec", self.ns(machine), *map(str, argv)], env=env, name=name)
        self.children.append(child)
        return child

    def pids(self, machine: str) -> list[int]:
        r = _ip("netns", "pids", self.ns(machine), check=False)
        return [int(p) for p in r.stdout.split()] if r.returncode == 0 else []

    # --- what crossed the wire -------------------------------------------------------------------------------

    def link_bytes(self, machine: str) -> tuple[int, int]:
        """(received, sent) bytes of ``machine``'s veth (``ip -s link``)."""
        r = _ip("-n", self.ns(machine), "-s", "-j", "link", "show", "dev", self.veth(machine))
        stats = json.loads(r.stdout)[0]["stats64"]
        return int(stats["rx"]["bytes"]), int(stats["tx"]["bytes"])

    # --- the end ---------------------------------------------------------------------------------------------

    def destroy(self) -> None:
        """Stop every child, kill by pid whatever still runs in the namespaces, remove the namespaces (their
        veths and the bridge go with them). Safe to call twice."""
        for child in self.children:
            try:
                child.close()
            except Exception:
                pass
        self.children = []
        for name in self.made:
            for sig in (signal.SIGTERM, signal.SIGKILL):
                pids = self.pids(name[len(self.prefix) :])
                for pid in pids:
                    try:
                        os.kill(pid, sig)
                    except ProcessLookupError:
                        pass
                deadline = time.monotonic() + 5
                while pids and time.monotonic() < deadline and self.pids(name[len(self.prefix) :]):
                    time.sleep(0.1)
        for name in reversed(self.made):
            _ip("netns", "delete", name, check=False)
        self.made = []

    def remaining(self) -> list[str]:
        """The lab's namespaces that still exist (after :meth:`destroy`: none)."""
        r = _ip("netns", "list", check=False)
        names = {line.split()[0] for line in r.stdout.splitlines() if line.strip()}
        return sorted(n for n in names if n.startswith(self.prefix))
