"""Pick a ROS_DOMAIN_ID that no other run on this machine holds, and keep it while in use.

Each domain in use is held by an exclusive ``flock`` on ``$TMPDIR/puma_ppc_domains/<id>.lock``;
the lock dies with the process, so a crashed run never leaks a domain.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

DOMAIN_RANGE = range(20, 100)   # Fast DDS: 0..232 are valid; stay inside the usual 0..101
#: The environment a user's ROS setup may hold that a run's graph drops: peers and discovery
#: servers reached whatever the discovery range (rmw's ROS_STATIC_PEERS, Fast DDS's discovery
#: server and XML profiles, which can name initial peers), and ROS_LOCALHOST_ONLY (deprecated
#: in Jazzy, in conflict with the range).
BEYOND_LOCALHOST = ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER", "ROS_SUPER_CLIENT",
                    "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                    "ROS_LOCALHOST_ONLY")


class DomainLease:
    """An exclusively held ROS domain id; release with :meth:`close` (or use as a context)."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd = fd

    def env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """A copy of ``base`` (default os.environ) confined to this domain and to localhost:
        without what would reach past it (:data:`BEYOND_LOCALHOST`)."""
        env = dict(os.environ if base is None else base)
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        for name in BEYOND_LOCALHOST:
            env.pop(name, None)
        return env

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> "DomainLease":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def lease_domain(start: int | None = None) -> DomainLease:
    """Hold the first free domain id, scanning from ``start`` (default: derived from the pid)."""
    folder = Path(tempfile.gettempdir()) / "puma_ppc_domains"
    folder.mkdir(exist_ok=True)
    ids = list(DOMAIN_RANGE)
    first = (os.getpid() % len(ids)) if start is None else ids.index(start)
    for domain_id in ids[first:] + ids[:first]:
        fd = os.open(folder / f"{domain_id}.lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        return DomainLease(domain_id, fd)
    raise RuntimeError(f"every ROS domain in {DOMAIN_RANGE} is in use on this machine")


class FolderBusy(RuntimeError):
    """Another run holds the output folder."""


def lock_folder(folder: Path) -> DomainLease:
    """Hold ``folder/.run.lock`` (an exclusive ``flock`` that dies with its holder, like the
    domains), so that two runs never write into one output folder; FolderBusy if held."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / ".run.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise FolderBusy(f"output folder {folder} is in use by another run (pid {holder}); "
                         f"wait for it to end, or choose another folder with --out") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return DomainLease(-1, fd)
