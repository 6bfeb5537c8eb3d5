"""numba's ``njit``, numba's numpy support imported without its BLAS probe.

numba imports its numpy support (``numba.np.arraymath``) when it first loads or compiles a
function, and that module checks whether BLAS is there by importing ``scipy.linalg``:
0.1-0.3 s, a fifth of a process's start-up here (the node's, ``analyze``'s two). No
compiled function of this package calls BLAS (``np.dot``, ``@``, ``np.linalg``), so the
support is imported here with ``scipy.linalg.cython_blas`` hidden, and finds none at
once. That answer only chooses how numba's ``np.convolve`` and ``np.correlate`` take
inner products (a plain loop); ``np.dot`` and ``np.linalg`` still work in any function
compiled afterwards in the process, which imports scipy's BLAS when it compiles one
(tested). If anything goes wrong here, numba imports its support as usual, when it needs
it.
"""

from __future__ import annotations

import sys

from numba import njit

__all__ = ['njit']

#: The module numba's numpy support imports to find BLAS.
BLAS_PROBE = 'scipy.linalg.cython_blas'


def _import_numpy_support() -> None:
    if 'numba.np.arraymath' in sys.modules or BLAS_PROBE in sys.modules:
        return  # loaded already, or the probe would be free
    sys.modules[BLAS_PROBE] = None  # type: ignore[assignment]  # importing it now fails
    try:
        import numba.np.arraymath  # noqa: F401
    except Exception:  # numba imports it again when it needs it, probing as usual
        pass
    finally:
        if BLAS_PROBE in sys.modules and sys.modules[BLAS_PROBE] is None:
            del sys.modules[BLAS_PROBE]


_import_numpy_support()
