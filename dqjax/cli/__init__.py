"""dqjax: smooth, evaluate, plot and tune trajectories of rigid-body poses.

    dqjax demo                          the built-in synthetic example, with errors
    dqjax smooth IN OUT                 smooth a trajectory file (the default filter)
    dqjax stream [IN] --lag S --filter F
                                        smooth TUM lines as they arrive (a fixed lag)
    dqjax eval EST GT                   ATE and RPE of an estimate against a ground truth
    dqjax plot FILE... -o fig.png       draw trajectories (and their errors)
    dqjax tune EST... --truth GT... -o tuned.json
                                        learn a filter from estimates and their truth
    dqjax topics FILE                   what a ROS bag or MCAP file holds

Files may be TUM, KITTI, EuRoC or CSV (guessed unless --format is given), or a topic of a
ROS 1 bag, a ROS 2 bag or an MCAP file (FILE --topic T, or FILE:T; the ros extra). Exit
status 0 on success and 2 on bad input, with a one-line message (the traceback with
--debug). Compiled kernels are kept in a compilation cache (DQJAX_CACHE_DIR, else
~/.cache/dqjax/jax), so a second run does not compile again; --no-cache or DQJAX_NO_CACHE=1
turns it off.
"""

# One module per command (demo, smooth, stream, eval, plot, tune, topics), each defining its
# arguments (`add`) and its run (`run`); this module's docstring is the top-level --help.

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import threading
import warnings
from typing import Any

from . import demo, plot, smooth, stream, topics, tune
from . import eval as evaluate

__all__ = ["main", "parser"]

COMMANDS = (demo, smooth, stream, evaluate, plot, tune, topics)


def parser() -> argparse.ArgumentParser:
    """The argument parser of every command (each module adds its own)."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="show the traceback on errors")
    common.add_argument("--no-cache", action="store_true", help="do not use the compilation cache")
    p = argparse.ArgumentParser(
        prog="dqjax", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--version", action="version", version=f"dqjax {_version()}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add(sub, common)
    return p


def main(argv: list[str] | None = None) -> int:
    """Runs the command line on ``argv`` (default ``sys.argv[1:]``); the exit status."""
    p = parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:  # the command alone: what it does and its commands
        p.print_help()
        return 2
    try:
        args, extra = p.parse_known_args(argv)
        # argparse gives an optional positional (smooth's OUT) nothing when options stand
        # between it and the first positional: ``smooth IN --topic T OUT`` takes OUT here
        if extra and getattr(args, "output", "") is None and len(extra) == 1:
            if not extra[0].startswith("-"):
                args.output, extra = extra[0], []
        if extra:
            p.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as e:  # usage errors (2, argparse's message printed) and --help (0)
        return int(e.code or 0)
    # a terminated run unwinds (SystemExit), so that a write in progress removes its
    # temporary file; an output is renamed into place only when complete
    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    shown = warnings.showwarning
    warnings.showwarning = _warning  # the library's warnings in one line each, in its words
    try:
        return args.run(args)
    except BrokenPipeError:  # the reader went away (`dqjax eval ... | head -1`): not an error
        _quiet_stdout()
        return 0
    except (ValueError, OSError, ImportError) as e:
        if args.debug:
            raise
        print(f"dqjax: error: {_one_line(e)}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = shown
        if main_thread:
            signal.signal(signal.SIGTERM, old)


def _warning(message: Any, category: Any, *args: Any, **kwargs: Any) -> None:
    """A warning of the library on standard error as one line, in the command line's words
    (:func:`_one_line`)."""
    print(f"dqjax: warning: {_one_line(Warning(str(message)))}", file=sys.stderr)


#: The library's spellings of what the command line calls by its flags.
_FLAGS = (("extrapolate=True", "--extrapolate"), ("overwrite=True", "--force"), ("at= ", "--at "),
          ("covariance=<a (6, 6) array>", "--noise RX RY RZ TX TY TZ"),
          ("covariance=True", "--covariance"))  # fmt: skip
#: A message's leading name of the library function that raised it (``fit: ...``,
#: ``smooth(at=): ...``, ``Auto.choose: ...``), not a file (``run.tum:3: ...``).
_INTERNAL = re.compile(r"^[A-Za-z_][A-Za-z_]*(\.[A-Za-z_]+)*(\(\w+=\))?: ")


#: The first names of the library's dotted spellings in its messages (``io.read: ...``).
_MODULES = frozenset({"dqjax", "dualquat", "quat", "io", "metrics", "synthetic", "online",
                      "tune", "filters", "losses", "align", "plot", "fleet"})  # fmt: skip


def _is_internal(name: str) -> bool:
    """Whether a message's leading ``name`` is the library's (a function, ``Class.method``,
    ``module.function``), not a file the message is about (``run.tum``, a folder)."""
    head = name.split("(")[0].split(".")[0]
    if os.path.exists(name):
        return False
    return "." not in name.split("(")[0] or head[:1].isupper() or head in _MODULES


def _one_line(e: Exception) -> str:
    """The first line of an error in the command line's words: no library function's name
    before it, flags for the library's keyword spellings."""
    if isinstance(e, OSError) and e.filename and e.strerror:
        return f"{e.filename}: {e.strerror}"
    text = str(e).strip()
    line = text.splitlines()[0] if text else type(e).__name__
    m = _INTERNAL.match(line)
    if m and _is_internal(m.group(0)[:-2]):
        line = line[m.end() :]
    for word, flag in _FLAGS:
        line = line.replace(word, flag)
    return line


def _terminate(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dqjax")
    except PackageNotFoundError:  # a source tree on the path, not installed
        return "unknown"


def _quiet_stdout() -> None:
    """Point standard output at the null device, so that the interpreter's final flush of
    a closed pipe raises nothing."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
