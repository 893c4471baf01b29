"""Hold a ROS_DOMAIN_ID that no other run on this machine holds, while it is in use: one the
user chose (:func:`hold_domain`, :func:`chosen_domain`) or the first free one (:func:`lease_domain`).

Each domain in use is held by an exclusive ``flock`` on ``$TMPDIR/puma_ppc_domains/<id>.lock``,
which holds the holder's pid; the lock dies with the process, so a crashed run never leaks a
domain.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

DOMAIN_RANGE = range(20, 100)   # leased ones: inside the usual 0..101
VALID_DOMAINS = range(0, 233)   # what Fast DDS can open on Linux (ROS 2's domain id guide)
#: Set by :meth:`DomainLease.env` to the domain it leased: its ROS_DOMAIN_ID was given by a
#: process of the project (a test session, a sweep), not chosen by the user, so a run started
#: beneath it leases its own (:func:`chosen_domain`).
LEASED = "PUMA_PPC_LEASED_DOMAIN"
#: The environment a user's ROS setup may hold that a run's graph drops: peers and discovery
#: servers reached whatever the discovery range (rmw's ROS_STATIC_PEERS, Fast DDS's discovery
#: server and XML profiles, which can name initial peers), and ROS_LOCALHOST_ONLY (deprecated
#: in Jazzy, in conflict with the range).
BEYOND_LOCALHOST = ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER", "ROS_SUPER_CLIENT",
                    "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                    "ROS_LOCALHOST_ONLY")


class DomainBusy(RuntimeError):
    """The domain asked for is held by another run of this machine, every domain of
    :data:`DOMAIN_RANGE` is, or the folder of the leases cannot be used; one line."""


class DomainLease:
    """An exclusively held ROS domain id; release with :meth:`close` (or use as a context)."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd = fd

    def env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """A copy of ``base`` (default os.environ) confined to this domain and to localhost:
        without what would reach past it (:data:`BEYOND_LOCALHOST`)."""
        env = dict(os.environ if base is None else base)
        env["ROS_DOMAIN_ID"] = env[LEASED] = str(self.domain_id)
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


def _folder() -> Path:
    """The folder of the leases; DomainBusy naming it when it cannot be made or written."""
    folder = Path(tempfile.gettempdir()) / "puma_ppc_domains"
    try:
        folder.mkdir(exist_ok=True)
    except OSError as err:
        raise DomainBusy(f"{folder}: the folder of the ROS domain leases cannot be made "
                         f"({err.strerror or err}): point TMPDIR at a writable folder") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise DomainBusy(f"{folder}: the folder of the ROS domain leases is not writable: "
                         f"point TMPDIR at a writable folder")
    return folder


def _try_hold(folder: Path, domain_id: int) -> DomainLease | None:
    """The lease of ``domain_id``, or None while another process holds it (or its lock file,
    another user's, cannot be opened)."""
    try:
        fd = os.open(folder / f"{domain_id}.lock", os.O_RDWR | os.O_CREAT, 0o644)
    except PermissionError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return DomainLease(domain_id, fd)


def lease_domain(start: int | None = None) -> DomainLease:
    """Hold the first free domain id, scanning from ``start`` (default: derived from the pid)."""
    folder = _folder()
    ids = list(DOMAIN_RANGE)
    first = (os.getpid() % len(ids)) if start is None else ids.index(start)
    for domain_id in ids[first:] + ids[:first]:
        lease = _try_hold(folder, domain_id)
        if lease is not None:
            return lease
    raise DomainBusy(f"every ROS domain from {DOMAIN_RANGE.start} to {DOMAIN_RANGE.stop - 1} "
                     f"is held by another run on this machine: wait for one to end, or "
                     f"export ROS_DOMAIN_ID with a free domain")


def hold_domain(domain_id: int, what: str = "") -> DomainLease:
    """Hold ``domain_id`` (the user's choice, ``what`` names where it came from, e.g.
    ``ROS_DOMAIN_ID=37``); DomainBusy naming the holder's pid if another run holds it."""
    folder = _folder()
    lease = _try_hold(folder, domain_id)
    if lease is None:
        try:
            holder = (folder / f"{domain_id}.lock").read_text().strip() or "?"
        except OSError:
            holder = "?"
        raise DomainBusy(f"{what or f'domain {domain_id}'}: another run on this machine holds "
                         f"ROS domain {domain_id} (pid {holder}); choose another, or unset "
                         f"ROS_DOMAIN_ID to be given a free one")
    return lease


def chosen_domain(environ: dict[str, str], flag: int | None = None) -> tuple[int, str] | None:
    """The domain the user chose, with where it came from: ``flag`` (``--domain``), else an
    exported ROS_DOMAIN_ID that no process of the project leased (:data:`LEASED`); None when
    there is none, so one is leased. ValueError naming the value when it is not a domain id."""
    if flag is not None:
        return flag, f"--domain {flag}"
    text = environ.get("ROS_DOMAIN_ID", "").strip()
    if not text or text == environ.get(LEASED):
        return None
    what = f"ROS_DOMAIN_ID={environ['ROS_DOMAIN_ID']}"
    try:
        domain_id = int(text)
    except ValueError:
        domain_id = -1
    if domain_id not in VALID_DOMAINS:
        raise ValueError(f"{what}: not a ROS domain id (a whole number from "
                         f"{VALID_DOMAINS.start} to {VALID_DOMAINS.stop - 1}); set one, or "
                         f"unset it to be given a free one")
    return domain_id, what


class FolderBusy(RuntimeError):
    """Another run holds the output folder."""


def folder_holder(path: Path) -> str | None:
    """The pid of the run that holds the output folder ``path`` is in (its ``.run.lock``,
    or that of a folder above it, held by :func:`lock_folder` in a live process), or None;
    nothing is created or locked."""
    for folder in Path(path).absolute().parents:
        lock = folder / ".run.lock"
        try:
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
        except BlockingIOError:
            return os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
        finally:
            os.close(fd)
    return None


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
