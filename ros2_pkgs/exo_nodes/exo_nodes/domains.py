"""Which ROS domain a graph runs on, so that two graphs started side by side never hear each other.

- The user chose (`--domain N`, or ROS_DOMAIN_ID set in the environment): that domain, so
  other ROS tools pointed at it see the replay. A second graph on the same domain is told
  in one line by the flow protocol (flow.RunFilter) and the newer one stops.
- Nobody chose (ROS_DOMAIN_ID unset): a free domain of the graph's own, with localhost
  discovery. Free = no other launcher holds its lock file (`LOCK_DIR/<N>.lock`, an exclusive
  `fcntl.flock` held for the run; the kernel releases it when the holder dies, so a killed
  run leaves no stale lock).

A domain taken by some ROS process that does not use these locks (a hand-started node on
domain 7) is not detected here; the flow protocol's foreign-run line still tells.
"""

from __future__ import annotations

import fcntl
import os
import random
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Mapping

from exo_nodes.graph import DOMAIN_RANGES, GraphError

LOCK_DIR = Path(os.environ.get("EXO_DOMAIN_LOCK_DIR", "/tmp/exo-ros-domains"))
DOMAIN_ENV = "ROS_DOMAIN_ID"
DISCOVERY_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"


@dataclass
class DomainLease:
    """A domain for one graph; `release()` (or the process ending) frees it."""

    domain: int
    chosen_by_user: bool
    _lock: IO | None = None

    def release(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing the descriptor drops the flock
            self._lock = None

    def env(self, base: Mapping[str, str] | None = None) -> dict[str, str]:
        """`base` (default os.environ) with this domain; an own domain also gets localhost
        discovery (a user's domain keeps the user's discovery range)."""
        env = dict(os.environ if base is None else base)
        env[DOMAIN_ENV] = str(self.domain)
        if not self.chosen_by_user:
            env[DISCOVERY_ENV] = "LOCALHOST"
        return env

    def __enter__(self) -> "DomainLease":
        return self

    def __exit__(self, *_exc) -> None:
        self.release()


def _open_locked(domain: int, lock_dir: Path, shared: bool) -> IO | None:
    """The domain's lock file, flocked (shared or exclusive, never waiting), or None if held."""
    lock_dir.mkdir(parents=True, exist_ok=True)
    handle = open(lock_dir / f"{domain}.lock", "a+")
    try:
        fcntl.flock(handle, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    return handle


def _try_lock(domain: int, lock_dir: Path, shared: bool = False) -> IO | None:
    """An exclusive lock for a domain of the graph's own (its file names the holder's pid); a
    shared one for a user's domain, so that no graph picks it as free while the user's runs on
    it (several may share it)."""
    handle = _open_locked(domain, lock_dir, shared)
    if handle is None or shared:
        return handle
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


def domain_is_free(domain: int, lock_dir: Path | None = None) -> bool:
    """No graph holds `domain` now, its own or a user's (a snapshot: the lease is what holds it)."""
    handle = _open_locked(domain, LOCK_DIR if lock_dir is None else lock_dir, shared=False)
    if handle is None:
        return False
    handle.close()
    return True


def lease_domain(requested: int | None = None, env: Mapping[str, str] | None = None,
                 lock_dir: Path | None = None) -> DomainLease:
    """The domain a graph runs on: `requested`, else the environment's ROS_DOMAIN_ID, else a
    free one (locked for as long as the lease lives). Raises GraphError if none is free."""
    env = os.environ if env is None else env
    lock_dir = LOCK_DIR if lock_dir is None else lock_dir
    if requested is None and env.get(DOMAIN_ENV, "").strip():
        try:
            requested = int(env[DOMAIN_ENV])
        except ValueError as err:
            raise GraphError("launcher", f"ROS_DOMAIN_ID={env[DOMAIN_ENV]!r} is not a number") from err
    if requested is not None:
        if not any(requested in r for r in (range(0, 102), range(215, 233))):
            raise GraphError("launcher", f"ROS domain {requested} is outside the valid ranges 0-101, 215-232")
        return DomainLease(requested, chosen_by_user=True, _lock=_try_lock(requested, lock_dir, shared=True))
    candidates = [d for r in DOMAIN_RANGES for d in r]
    random.Random(os.getpid()).shuffle(candidates)
    for domain in candidates:
        lock = _try_lock(domain, lock_dir)
        if lock is not None:
            return DomainLease(domain, chosen_by_user=False, _lock=lock)
    raise GraphError("launcher", f"no free ROS domain: all {len(candidates)} are locked under {lock_dir}")
