"""What our command lines share: an expected failure is one line naming it, the traceback is behind ``--debug``."""

import shlex
import signal
import sys
import threading
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import gymnasium as gym

from sb3_multicritic.common.joint_envs import MissingExtraError

#: Failures a user causes (bad input, a missing, corrupt or unwritable file, a full disk, an unknown env id, an extra
#: not installed): one line. Anything else is a bug and keeps its traceback.
EXPECTED_ERRORS = (ValueError, TypeError, KeyError, OSError, zipfile.BadZipFile, gym.error.Error, MissingExtraError)
DEBUG_FLAG = "--debug"


@contextmanager
def sigterm_as_ctrl_c() -> Iterator[None]:
    """
    In the block, SIGTERM (``kill``, a scheduler stopping the job) raises KeyboardInterrupt as Ctrl-C does, so that
    what handles Ctrl-C (a checkpoint, rl_zoo3's save of the model) handles it too; only in the main thread and over
    the default handler.
    """
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def add_debug_flag(parser) -> None:
    """List ``--debug`` in a command's ``--help`` (:func:`run_command` consumes it)."""
    parser.add_argument(DEBUG_FLAG, action="store_true", help="show the full traceback of an error")


def run_command(main: Callable[[list[str]], None], argv: list[str] | None = None) -> None:
    """
    Run a command's ``main(argv)``: an expected error (:data:`EXPECTED_ERRORS`) prints ``error: <message>`` on one
    line and exits with 1, Ctrl-C prints one line and exits with 130; with ``--debug`` both raise as they are.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = DEBUG_FLAG in argv
    if debug:
        argv.remove(DEBUG_FLAG)
    try:
        main(argv)
    except KeyboardInterrupt as interrupt:
        if debug:
            raise
        told = str(interrupt) or "interrupted (what was saved is kept)"
        print(f"{told}; resume with: {command_line(argv)}", file=sys.stderr)
        raise SystemExit(130) from None
    except EXPECTED_ERRORS as error:
        if debug:
            raise
        message = " ".join(str(error).split()) or type(error).__name__
        print(f"error: {message} ({type(error).__name__}; {DEBUG_FLAG} shows the traceback)", file=sys.stderr)
        raise SystemExit(1) from None


def command_line(argv: list[str]) -> str:
    """The command line that ran this process with the arguments ``argv``: ``python -m <package> ...`` or the script."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    program = f"python -m {spec.name.removesuffix('.__main__')}" if spec is not None else Path(sys.argv[0]).name
    return " ".join([program, *map(shlex.quote, argv)])


def parse_key_values(items: list[str], flag: str = "--env-kwargs") -> dict:
    """``["n_drones:8", "wind:gusts"]`` to ``{"n_drones": 8, "wind": "gusts"}`` (values read as YAML)."""
    import yaml

    pairs = {}
    for item in items:
        if ":" not in item:
            raise ValueError(f"{flag} expects key:value pairs, got {item!r}")
        key, value = item.split(":", 1)
        pairs[key] = yaml.safe_load(value)
    return pairs
