"""The process settings of our commands: freed activations are reused, not faulted in again."""

import subprocess
import sys

import pytest

PROGRAM = """
import resource, sys, torch as th
from sb3_multicritic.tools.runtime import keep_freed_memory
applied = keep_freed_memory() if sys.argv[1] == "keep" else None
def minibatch():  # activations allocated, first touched, then freed: blocks of 64 MB, above glibc's dynamic
    blocks = [th.ones(1 << 24) for _ in range(3)]  # mmap threshold (at most 32 MB), so each is mapped anew by default
minibatch()  # the heap grows once
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    minibatch()
print(applied, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def page_faults(mode: str) -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", PROGRAM, mode], capture_output=True, text=True, check=True).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_keep_freed_memory_stops_refaulting_freed_blocks():
    applied, kept = page_faults("keep")
    _, default = page_faults("default")
    assert applied == "True"
    assert default > 10 * 3 * 16_000  # unmapped on free: each block's 16,384 pages are faulted in again
    assert kept < default / 10  # at most a block more as the heap settles
