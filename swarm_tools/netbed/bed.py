"""The test bed itself: namespaces and links made, and always removed.

``with Bed(plan) as bed:`` makes the bridge namespace, one namespace per host, a veth pair
from each host's ``eth0`` to the bridge, and a ``sink`` veth per host (down: what is
redirected there is dropped, see :mod:`swarm_tools.netbed.impair`). Nothing is made in the
root namespace: every link is created inside the bed's namespaces, so removing the
namespaces removes every link. Leaving the block removes them, on an exception too; a
SIGTERM is turned into an exception so that it does as well. :func:`cleanup` removes what a
crashed earlier run left (every namespace named ``<prefix>-*``).
"""

from __future__ import annotations

import contextlib
import signal
from types import FrameType, TracebackType

from swarm_tools.netbed.ip import in_netns, run
from swarm_tools.netbed.plan import PREFIX_LEN, Host, Plan


class TerminatedError(Exception):
    """The process got SIGTERM while the bed existed."""


def namespaces(prefix: str) -> list[str]:
    """The namespaces named ``<prefix>-*`` that exist now."""
    out = run(["ip", "netns", "list"], check=False)
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    return [n for n in names if n.startswith(f"{prefix}-")]


def cleanup(prefix: str) -> list[str]:
    """Remove every namespace ``<prefix>-*`` (and with them their links); those removed."""
    gone = []
    for ns in namespaces(prefix):
        run(["ip", "netns", "delete", ns], check=False)
        gone.append(ns)
    return gone


def _host(plan: Plan, host: Host) -> None:
    br, ns = plan.bridge_netns, host.netns
    run(["ip", "netns", "add", ns])
    run(in_netns(ns, ["ip", "link", "set", "lo", "up"]))
    run(in_netns(br, ["ip", "link", "add", host.port, "type", "veth", "peer", "name", "eth0",
                      "netns", ns]))  # fmt: skip
    run(in_netns(br, ["ip", "link", "set", host.port, "master", "br0", "up"]))
    run(in_netns(ns, ["ip", "addr", "add", f"{host.address}/{PREFIX_LEN}", "dev", "eth0"]))
    run(in_netns(ns, ["ip", "link", "set", "eth0", "up"]))
    run(in_netns(ns, ["ip", "link", "add", "sink0", "type", "veth", "peer", "name", "sink1"]))


class Bed:
    """The namespaces and links of ``plan``, made on entry and removed on exit."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self._old_term: object = None

    def __enter__(self) -> Bed:
        cleanup(self.plan.prefix)  # an earlier crashed run's leftovers
        self._old_term = signal.signal(signal.SIGTERM, self._on_term)
        try:
            br = self.plan.bridge_netns
            run(["ip", "netns", "add", br])
            run(in_netns(br, ["ip", "link", "add", "br0", "type", "bridge"]))
            run(in_netns(br, ["ip", "link", "set", "br0", "up"]))
            for host in self.plan.hosts:
                _host(self.plan, host)
        except BaseException:
            self.close()
            raise
        return self

    def _on_term(self, signum: int, frame: FrameType | None) -> None:
        raise TerminatedError(f"signal {signum}")

    def command(self, host: str, command: list[str]) -> list[str]:
        """``command`` run on ``host`` (its namespace)."""
        return in_netns(self.plan.host(host).netns, command)

    def close(self) -> None:
        cleanup(self.plan.prefix)
        if self._old_term is not None:
            with contextlib.suppress(TypeError, ValueError):
                signal.signal(signal.SIGTERM, self._old_term)  # type: ignore[arg-type]
            self._old_term = None

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
