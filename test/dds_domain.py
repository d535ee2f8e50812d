"""A DDS domain of its own for a test process: all suites on one machine share localhost DDS,
and two test processes in one domain take each other's drives and services (two suites at
once then fail where either alone passes). A domain is claimed with a lock file that this
process holds until it exits, so no other process claiming the same way gets it, whatever
its pid. No rclpy here: the ROS-free run imports it too."""
from __future__ import annotations

import fcntl
import os
import tempfile
from typing import IO

#: Domains to claim from: 0 (the default, a user's ROS) left out; on Linux a domain above
#: 101 puts its DDS ports in the ephemeral range (ROS 2's "The ROS_DOMAIN_ID" concept page).
FIRST_DOMAIN, LAST_DOMAIN = 1, 101
#: Fixed domains of the package's own tools, never claimed: the demo's default
#: (cli/demo.py) and benchmarks/bench_node.py's two.
RESERVED = frozenset({73, 98, 99})
_held: list[IO[str]] = []  # the lock files of this process's domains, open until it exits


def claim_domain_id() -> int:
    """A domain no other process on this machine has claimed, held for this process's life;
    the search starts at a pid-dependent domain, so concurrent claims rarely contend."""
    count = LAST_DOMAIN - FIRST_DOMAIN + 1
    for k in range(count):
        domain = FIRST_DOMAIN + (os.getpid() + k) % count
        if domain in RESERVED:
            continue
        lock = open(os.path.join(tempfile.gettempdir(),
                                 f'odom_laser_calib_dds_domain_{domain}.lock'), 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _held.append(lock)
        return domain
    raise RuntimeError(f'every DDS domain {FIRST_DOMAIN}..{LAST_DOMAIN} is claimed by another '
                       f'test process on this machine')
