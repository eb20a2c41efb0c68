"""Stopping a training command by a signal once it has logged an update, as a user or a scheduler does."""

import subprocess
import time
from pathlib import Path


def signal_once_logged(command: list[str], root: Path, log_pattern: str, signum: int, timeout: float = 120) -> tuple[int, str]:
    """
    Start ``command``, send it ``signum`` as soon as a file ``root.glob(log_pattern)`` holds a logged update, wait for
    it to end.

    :return: its exit status and its standard error
    """
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout
        while not [path for path in root.glob(log_pattern) if path.stat().st_size > 0]:
            assert time.monotonic() < deadline and process.poll() is None, "the training did not log an update in time"
            time.sleep(0.2)
        process.send_signal(signum)
        _, err = process.communicate(timeout=timeout)
    finally:
        process.kill()
    return process.returncode, err
