"""Pin the bundled OpenBLAS libraries to one thread (small matrices; thread hand-off costs ms)."""

from __future__ import annotations

import ctypes
import glob
import os

import numpy as np
import scipy

_SYMBOLS = (
    'scipy_openblas_set_num_threads64_',
    'scipy_openblas_set_num_threads',
    'openblas_set_num_threads64_',
    'openblas_set_num_threads',
)


def limit_blas_threads(n: int = 1) -> int:
    """Set the thread count of every OpenBLAS bundled with numpy/scipy; return how many were set.

    On this 2-core machine OpenBLAS' worker threads turn a 32 x 32 factorisation into
    milliseconds whenever another process runs; the controller's matrices are tiny.
    """
    done = 0
    dirs = [
        os.path.join(os.path.dirname(os.path.dirname(mod.__file__)), f'{mod.__name__}.libs')
        for mod in (np, scipy)
    ]
    for d in dirs:
        for path in glob.glob(os.path.join(d, '*openblas*.so*')):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for sym in _SYMBOLS:
                fn = getattr(lib, sym, None)
                if fn is not None:
                    fn(ctypes.c_int(n))
                    done += 1
                    break
    return done
