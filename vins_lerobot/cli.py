"""What every command-line stage shares: Ctrl-C and SIGTERM end in one line, not a traceback."""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable


class Interrupted(BaseException):
    """SIGTERM, raised where the program is, so `finally` blocks and context managers clean up."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


def raise_interrupted(signum, frame):
    raise Interrupted(128 + signum)


def run_cli(main: Callable[[], int], kept: str) -> int:
    """Run a CLI's `main`; on Ctrl-C (also from a background job, which inherits SIGINT ignored) or SIGTERM,
    print `interrupted: <kept>` (what is on disk now) and exit 130 / 143 without waiting on library threads."""
    signal.signal(signal.SIGTERM, raise_interrupted)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return main()
    except (KeyboardInterrupt, Interrupted) as e:
        print(f"\ninterrupted: {kept}", file=sys.stderr)  # a progress bar may hold the line
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(e.code if isinstance(e, Interrupted) else 130)
