"""Memory a configuration will need, estimated before anything is built, against what this machine has free: a size
that cannot fit is refused in one line naming both numbers, not met by the kernel's OOM killer or a traceback."""

from __future__ import annotations

import os

FLOAT_BYTES = 4


class TooLarge(ValueError):
    """A configuration would need more memory than this machine has free."""


def available_bytes() -> int:
    """The memory the kernel says is available (MemAvailable, else the physical memory), under this process's
    address-space limit and its cgroup's, where either is set."""
    import resource

    limits = [os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")]
    try:
        with open("/proc/meminfo") as f:
            limits += [int(line.split()[1]) * 1024 for line in f if line.startswith("MemAvailable:")]
    except OSError:
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        limits.append(soft)
    try:
        cgroup = open("/sys/fs/cgroup/memory.max").read().strip()
        if cgroup.isdigit():
            limits.append(int(cgroup))
    except OSError:
        pass
    return min(limits)


def check_fits(what: str, floats: float, fix: str) -> None:
    """Refuse `what` when its `floats` (32-bit values held at once) exceed the memory available."""
    needed, free = floats * FLOAT_BYTES, available_bytes()
    if needed > free:
        raise TooLarge(f"{what} needs about {needed / 2**30:,.1f} GiB, more than the {free / 2**30:.1f} GiB this machine"
                       f" has available: {fix}")


def mlp_floats(width: int, hidden_layers: int) -> float:
    """The weights of one of the policies' MLPs of this width and depth, whatever its input and output sizes (a
    lower bound: the inputs add width x their size)."""
    return float(width) * width * max(hidden_layers - 1, 0) + 2.0 * width
