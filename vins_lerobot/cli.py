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
    """SIGTERM (or a signal a library turned into an error), raised where the program is, so `finally` blocks and
    context managers clean up."""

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
    from vins_lerobot.locks import drop_locks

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
        code = main()
    except BaseException as e:
        if isinstance(e, Exception) and not _received and is_disk_full(e):
            line = disk_full_line(e, _output[-1] if _output else None)
            print(f"\n{Path(sys.argv[0]).name}: error: {line} ({_kept[-1]() if callable(_kept[-1]) else _kept[-1]})",
                  file=sys.stderr)
            return 1
        if not isinstance(e, KeyboardInterrupt | Interrupted) and not _received:
            raise
        _exit_interrupted(e.code if isinstance(e, Interrupted) else 128 + _received[-1] if _received else 130)
    if code and _received:  # a failure after a signal is the signal's doing, however main worded it
        _exit_interrupted(128 + _received[-1])
    return code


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


class ConfigError(ValueError):
    """A flag that does not parse into the stage's config: one line, exit 2."""


def parse_config(cls: type, argv: list[str] | None, description: str, flags: dict[str, str] | None = None,
                 extra: Callable[[str, str], bool] | None = None):
    """The stage's config dataclass, parsed from the command line by draccus (LeRobot's own parser), in LeRobot's
    spelling: `flags` maps a flag (`policy.path`) to the field it sets (`policy_path`). As with argparse, a bare
    boolean flag is true (`--overwrite`), `--no_X` sets X false, a list field takes the words after it
    (`--seed 1 2`), and a dashed spelling (`--output-dir`) is the underscored one. `extra(name, value)` may take a
    flag the config lacks (evaluate's `--policy.<field>` overrides). A bad flag ends the stage in one line naming
    it, exit 2, as argparse's errors do."""
    try:
        return _parse_config(cls, argv, description, flags, extra)
    except ConfigError as e:
        raise SystemExit(refused(str(e))) from None


def failed(message: str, code: int, prefix: str = "") -> int:
    """A stage's one error line, `<prefix>error: <message>`, and its exit status. After a signal the error is the
    signal's doing (a library caught the KeyboardInterrupt and raised its own error), so the stage ends as
    interrupted (raised, so that `finally` blocks on the way out still clean up)."""
    if _received and _kept:
        raise Interrupted(128 + _received[-1])
    print(f"{prefix}error: {message}", file=sys.stderr)
    return code


def refused(message: str) -> int:
    """Bad input's one line, as argparse words it (`make_demos.py: error: ...`); the exit status 2."""
    return failed(message, 2, prefix=f"{Path(sys.argv[0]).name}: ")


def _parse_config(cls, argv, description, flags, extra):
    import dataclasses
    import types
    import typing

    import draccus

    flags = dict(flags or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    to_field = {**{name: name for name in fields if name not in flags.values()}, **flags}  # one spelling a field
    to_flag = {field: flag for flag, field in flags.items()}

    def kind(field: str) -> str:
        hint = hints.get(field)
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        hint = args[0] if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(args) == 1 else hint
        return "bool" if hint is bool else "list" if typing.get_origin(hint) is list else "value"

    words = list(sys.argv[1:] if argv is None else argv)
    args: list[str] = []
    i = 0
    while i < len(words):
        word = words[i]
        i += 1
        if not word.startswith("--") or word == "--":
            args.append(word)
            continue
        name, eq, value = word[2:].partition("=")
        name = name.replace("-", "_")
        if not eq and name.startswith("no_") and kind(to_field.get(name[3:], "")) == "bool" and name[3:] in to_field:
            name, eq, value = name[3:], "=", "false"
        field = to_field.get(name)
        if field is None:
            if name in ("help", "config_path"):
                args.append(word)
                continue
            if not eq and i < len(words) and not words[i].startswith("--"):
                eq, value = "=", words[i]
                i += 1
            if extra is not None and eq and extra(name, value):
                continue
            raise ConfigError(f"unrecognized flag --{name}" + (f" ({', '.join('--' + f for f in sorted(to_field))})"
                                                                if len(to_field) < 40 else ""))
        if not eq:
            if kind(field) == "bool" and (i == len(words) or words[i].startswith("--")):
                eq, value = "=", "true"
            elif kind(field) == "list":
                taken = []
                while i < len(words) and not words[i].startswith("--"):
                    taken.append(words[i])
                    i += 1
                eq, value = "=", "[" + ",".join(taken) + "]"
            elif i < len(words):
                eq, value = "=", words[i]
                i += 1
            else:
                raise ConfigError(f"--{name} expects a value")
        args.append(f"--{field}={value}")

    def spelled(text: str) -> str:  # the parser's messages and help name fields: give them as flags
        import re

        text = re.sub(r"Missing required field\(s\) (.*) for \w+$", r"missing required flag(s) \1", text)
        text = re.sub(r"`(\w+)`", lambda m: f"--{to_flag.get(m.group(1), m.group(1))}", text)
        return re.sub(r"--(\w+)", lambda m: f"--{to_flag.get(m.group(1), m.group(1))}", text)

    parser = draccus.argparsing.ArgumentParser(config_class=cls, prog=Path(sys.argv[0]).name, description=description)

    def refuse(message: str):
        raise ConfigError(spelled(message))

    parser.parser.error = refuse
    import io

    if "--help" in args or "-h" in args:
        text = io.StringIO()
        with contextlib.redirect_stdout(text), contextlib.suppress(SystemExit):
            parser.parse_args(args)
        print(spelled(text.getvalue()).replace("--config_path str", "--config_path PATH"), end="")
        raise SystemExit(0)
    try:
        with help_text_only_for_help(args):  # no --help here: no field's help text is read
            return parser.parse_args(args)
    except Exception as e:
        if not type(e).__module__.startswith("draccus"):
            raise
        raise ConfigError(spelled(innermost_message(e))) from None


@contextlib.contextmanager
def help_text_only_for_help(argv: list[str]):
    """draccus (LeRobot's parser) re-reads the source of every config class for each field's help text, which
    only --help shows: about 10 s of a start on one core. Without --help, it gets none."""
    from draccus.wrappers import docstring

    original = docstring.get_attribute_docstring
    if not any(a in ("-h", "--help") for a in argv):
        docstring.get_attribute_docstring = lambda *args, **kwargs: docstring.AttributeDocString()
    try:
        yield
    finally:
        docstring.get_attribute_docstring = original


def own_reason(e: BaseException) -> str | None:
    """The last line of the first error in e's chain that is not draccus's own wrapping (a config's check, a bad
    number): what was wrong, where draccus says only that it could not build the class. None if there is none."""
    cause = e
    while cause is not None:
        if not type(cause).__module__.startswith("draccus") and str(cause).strip():
            return str(cause).strip().splitlines()[-1]
        cause = cause.__cause__ or cause.__context__
    return None


def innermost_message(e: BaseException) -> str:
    """What was wrong with the flag: the field the parser names (`steps`: ...) and the first cause that is not
    the parser's own wrapping (a config's check, a bad number), on one line."""
    outer = str(e).strip().splitlines()
    field = outer[0].split("`")[1] if outer and outer[0].startswith("`") and outer[0].count("`") >= 2 else None
    reason = own_reason(e) or (outer[0] if outer else type(e).__name__)
    return f"--{field}: {reason}" if field and not reason.startswith("`") else reason
