"""numba for the core's compiled kernels: :func:`jit` compiles a scalar function with numba
(cached on disk beside its module, no ``fastmath``, so LLVM may not reorder the arithmetic),
or returns it unchanged where numba is not installed; :func:`enabled` says whether callers
should take the compiled path (numba imports and ``CHASSIS_LAB_NO_NUMBA`` is not ``1``).

Every kernel has a numpy reference beside it, the path taken when :func:`enabled` is false, and a
test that the two agree.
"""
import os

try:
    import numba
except ImportError:          # the numpy paths still work
    numba = None


def _identity(f=None, **_):
    return f if f is not None else _identity


jit = numba.njit(cache=True) if numba is not None else _identity


def enabled():
    """True when the compiled paths are used: numba imports and CHASSIS_LAB_NO_NUMBA is not '1'."""
    return numba is not None and os.environ.get('CHASSIS_LAB_NO_NUMBA') != '1'
