"""Process settings for training small networks on CPU cores."""

import ctypes
import ctypes.util

import torch as th

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
_KEEP_BYTES = 1 << 30


def keep_freed_memory() -> bool:
    """
    Have glibc's allocator keep freed blocks for reuse instead of returning them to the system. A PPO update
    allocates and frees megabyte activations at every minibatch; glibc serves blocks that large with ``mmap``
    and unmaps them on free, so every minibatch first-touches fresh pages (some 30,000 page faults per
    ``train()`` of the navigation entry, about a tenth of its time). Blocks up to 1 GiB then come from the heap
    and up to 1 GiB of free heap is kept. The peak memory does not grow; the process keeps what it has peaked at.

    :return: whether the settings were applied (False where the C library is not glibc)
    """
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, _KEEP_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, _KEEP_BYTES))


def configure_cpu_training(n_threads: int = 1) -> None:
    """
    The settings our commands train with: ``n_threads`` torch threads (one per process is fastest for small
    networks on few cores) and :func:`keep_freed_memory`.
    """
    th.set_num_threads(n_threads)
    keep_freed_memory()
