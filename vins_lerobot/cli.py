"""What every command-line stage shares: LeRobot's flag spelling, and Ctrl-C and SIGTERM ending in one line, not a
traceback."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path


class Interrupted(BaseException):
    """SIGTERM, raised where the program is, so `finally` blocks and context managers clean up."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


_received: list[int] = []  # the signals run_cli's handlers were given
_kept: list[str | Callable[[], str]] = []  # run_cli's line of what is on disk (or what finds it out)
_output: list[Path] = []  # the path the stage writes, once main knows it (named when the disk fills up)


def writes_to(path: Path) -> None:
    """Tell run_cli the stage's output path, for the one line it prints if the disk fills up."""
    _output.append(Path(path))


_cleanups: list[Callable[[], None]] = []  # run before an interrupted stage exits, even from inside an import


def on_interrupt(cleanup: Callable[[], None]) -> None:
    """Run `cleanup` (idempotent: unwinding may have run its like already) before an interrupted stage exits: a
    signal inside an import exits at once, with no `finally` on the way."""
    _cleanups.append(cleanup)


def raise_interrupted(signum, frame):
    _received.append(signum)
    if _kept and _in_import(frame):  # an import may swallow the exception (a bare except); it writes nothing
        _end_import_helpers()
        _exit_interrupted(128 + signum, in_import=True)
    raise Interrupted(128 + signum)


def raise_keyboard_interrupt(signum, frame):
    _received.append(signum)
    if _kept and _in_import(frame):
        _end_import_helpers()
        _exit_interrupted(128 + signum, in_import=True)
    raise KeyboardInterrupt


def _end_import_helpers() -> None:
    """Kill the processes an import started (pyGLFW's library probe): left behind, they print a BrokenPipeError
    traceback after our last line. Linux lists a process's children under /proc; elsewhere there is nothing to do."""
    for children in Path("/proc/self/task").glob("*/children"):
        try:
            pids = children.read_text().split()
        except OSError:  # a thread that ended meanwhile
            continue
        for pid in pids:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


def _in_import(frame) -> bool:
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _exit_interrupted(code: int, in_import: bool = False):
    for cleanup in _cleanups:
        with contextlib.suppress(Exception):  # one that fails leaves what the next run's own checks find
            cleanup()
    kept = _kept[-1]() if callable(_kept[-1]) else _kept[-1]
    # Inside an import, sys.stderr may be a contextlib.redirect_stderr that would swallow the line.
    stream = (sys.__stderr__ or sys.stderr) if in_import else sys.stderr
    print(f"\ninterrupted: {kept}", file=stream)  # \n: a progress bar may hold the line
    sys.stdout.flush()
    sys.stderr.flush()
    stream.flush()
    release_named_semaphores()
    from vins_lerobot.atomic import drop_locks

    drop_locks()
    os._exit(code)


def run_cli(main: Callable[[], int], kept: str | Callable[[], str]) -> int:
    """Run a CLI's `main`; on Ctrl-C (also from a background job, which inherits SIGINT ignored) or SIGTERM,
    print `interrupted: <kept>` (what is on disk now; a function where that depends on how far the run got) and
    exit 130 / 143 without waiting on library threads. A full disk ends it in one line too (exit 1), once the
    stage's own cleanup has removed what it was writing.
    A signal inside an import ends the run at once (a library's import may catch any exception, or turn it into
    an ImportError); elsewhere it is raised, so that `finally` blocks clean up on the way out."""
    from vins_lerobot.disk import disk_full_line, is_disk_full

    _kept.append(kept)
    signal.signal(signal.SIGTERM, raise_interrupted)
    signal.signal(signal.SIGINT, raise_keyboard_interrupt)
    try:
        return main()
    except BaseException as e:
        if isinstance(e, Exception) and not _received and is_disk_full(e):
            line = disk_full_line(e, _output[-1] if _output else None)
            print(f"\n{Path(sys.argv[0]).name}: error: {line} ({_kept[-1]() if callable(_kept[-1]) else _kept[-1]})",
                  file=sys.stderr)
            return 1
        if not isinstance(e, KeyboardInterrupt | Interrupted) and not _received:
            raise
        _exit_interrupted(e.code if isinstance(e, Interrupted) else 128 + _received[-1] if _received else 130)


def committed_or(nothing: str, marker: list, depth: int = 1) -> Callable[[], str]:
    """run_cli's line for a stage that commits its result in one step, which holds a signal back until it is done:
    the result's folder (`depth` levels above `marker`'s file, appended once main knows it) if that file was written
    since now, else `nothing`."""
    import time

    started = time.time()

    def line() -> str:
        if marker and Path(marker[0]).exists() and Path(marker[0]).stat().st_mtime >= started:
            return f"the result was committed first: {Path(marker[0]).parents[depth - 1]}"
        return nothing

    return line


def release_named_semaphores() -> None:
    """os._exit skips the atexit hook that unlinks multiprocessing's named semaphores (a process pool's queues,
    tqdm's lock): unlink them before it, or the resource tracker warns of leaks after the last line."""
    util = sys.modules.get("multiprocessing.util")
    if util is not None:
        util._run_finalizers(0)


def as_completed(futures: Iterable[Future]) -> Iterator[Future]:
    """concurrent.futures.as_completed that Ctrl-C and SIGTERM interrupt at once: the kernel may hand a signal to
    one of a pool's threads, and Python runs its handler only when the main thread's wait returns, so the wait is
    a timed one (an untimed wait would ignore the signal until a job ends)."""
    pending = set(futures)
    while pending:
        done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
        yield from done


class ArgumentParser(argparse.ArgumentParser):
    """argparse with LeRobot's flag style: options are spelled with underscores and dotted groups
    (`--policy.path`, `--eval.n_episodes`, `--output_dir`); a dashed spelling of an option (`--output-dir`) is
    read as the same option, as transformers' HfArgumentParser does, so the two never mean different things."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *names, **kwargs):
        dashed = [n for n in names if n.startswith("--") and "-" in n[2:]]
        if dashed:
            raise ValueError(f"{dashed[0]}: spell options with underscores ({dashed[0][:2] + dashed[0][2:].replace('-', '_')})")
        return super().add_argument(*names, **kwargs)

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        known = {s for action in self._actions for s in action.option_strings}
        return super().parse_known_args([self._underscored(a, known) for a in args], namespace)

    @staticmethod
    def _underscored(arg: str, known: set[str]) -> str:
        if not arg.startswith("--"):
            return arg
        name, eq, value = arg.partition("=")
        spelled = "--" + name[2:].replace("-", "_")
        return spelled + eq + value if spelled in known else arg
