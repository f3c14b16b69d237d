"""One place for the numba JIT flags of every kernel.

``cache=True`` writes compiled machine code next to the sources (or to
``NUMBA_CACHE_DIR``), so only the first run on a machine pays the compile time.
"""

from __future__ import annotations

import numba

JIT_FLAGS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
#: for kernels with a ``prange`` loop; the thread count is set by the caller through
#: :func:`hctsweep.driver.runtime.set_threads` (the workflow passes Snakemake's ``{threads}``).
PARALLEL_FLAGS = dict(JIT_FLAGS, parallel=True)


def njit(*args, **kwargs):
    """``numba.njit`` with the project's flags (extra keyword arguments override)."""
    flags = dict(JIT_FLAGS, **kwargs)
    if args and callable(args[0]):
        return numba.njit(**flags)(args[0])
    return numba.njit(*args, **flags)


def njit_parallel(fn):
    return numba.njit(**PARALLEL_FLAGS)(fn)


def threaded() -> bool:
    """True when more than one numba thread is in force: the flag ``par`` that the callers
    of the kernels with a serial and a threaded path pass in (asking numba inside a cached
    kernel would tie the cache to the thread count)."""
    return numba.get_num_threads() > 1
