"""The block library's C kernels (``flowears.blocks._native``), loaded through ctypes.

One shared library built by ``pip install -e .`` (setup.py) from ``blocks/_native.c``, ``blocks/loc/_refine.c``,
``blocks/loc/_front.c``, ``blocks/sep/_average.c``, ``blocks/sep/_gss.c``, ``blocks/sep/_postfilter.c``,
``blocks/track/_kalman.c``, ``blocks/dsp/_ola.c`` and ``blocks/noise/_noise.c``; optional: without a compiler
every block runs its numpy path, as it does with ``FLOWEARS_NATIVE=0`` in the environment.  Each kernel
reproduces a numpy function's operations in their order (built without fused multiply-adds, except where numpy's
own loops fuse them: the complex products of ``_gss.c``, checked at start-up), so both paths give the same bits;
the tests compare them.  The one exception is the Kalman bank (``_kalman.c``), whose numpy code goes through BLAS
and numpy's own log/exp/arccos: there the paths agree to 1e-12 a step (its module says more).  ctypes and not
numba: importing numba and loading its cached code costs about 1 CPU-second in every process, half of what
ManyEars C spends on a whole 10 s recording; this library loads in a millisecond.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
from functools import lru_cache

_P = ctypes.c_void_p
_I = ctypes.c_int64

# each kernel's arguments: pointers (numpy arrays' .ctypes.data) and 64-bit integers; every kernel returns 0,
# or -1 when it could not allocate its scratch
SIGNATURES = {
    "flowears_refine": [_P, _I, _I, _I, _P, ctypes.c_int, _P, _P, _P, _I, _P, _P, _I, _P, _P],
    "flowears_fine_search": [_P, _I, _I, _I, _P, _I, _P, _I, _I, _P, _P, _P, _I, _P],
    "flowears_coarse_bounds": [_P, _I, _I, _I, _I, _P, _P, _I, _P, _I, _P],
    "flowears_clean": [_P, _P, _P, _P, _P, _P, _P, _P, _I, _I, _I, ctypes.c_float],
    "flowears_srp_front": [_P, _P, _I, _I, _I, _I, _I, _P, _I, ctypes.c_float, _P, ctypes.c_float, ctypes.c_float, _P,
                           ctypes.c_float, _P],
    "flowears_symmetric_average": [_P, _I, _I, _P, _I, _P],
    "flowears_gss_adapt": [_P, _P, _P, _P, _P, _I, _I, _I, ctypes.c_double, ctypes.c_float, ctypes.c_float,
                           ctypes.c_float, ctypes.c_int],
    "flowears_gss_fused_available": [],
    "flowears_gss_step": [_P, _P, _P, _P, _I, _I, _I, ctypes.c_double, ctypes.c_float, ctypes.c_float, ctypes.c_float,
                          ctypes.c_float, ctypes.c_float, ctypes.c_float, ctypes.c_int, ctypes.c_int, ctypes.c_int],
    "flowears_pf_recursion": [_P, _I, _I, _P, _P, _P, _P, _P, _P],
    "flowears_mcra_frame": [_P, _I, _I, _P, _P, ctypes.c_int, _P],
    "flowears_snr_weight_frame": [_P, _P, _I, _P, _P, ctypes.c_int, _P],
    "flowears_pf_smooth3": [_P, _I, _I, _P, _P],
    "flowears_pf_gain_arg": [_P, _P, _P, _P, _P, _P, _I, _I, _P, _P],
    "flowears_pf_log_gain": [_P, _P, _I, _I, _P, _I, _P, _P, _P],
    "flowears_overlap_add": [_P, _P, _I, _P, _P, _I, _I, _I, _I, _P],
    "flowears_kalman_imm_predict": [_I, _P, _P, _P, _P, _P, _P, _P, _P],
    "flowears_kalman_log_likelihood": [_I, _I, _P, _P, ctypes.c_double, ctypes.c_double, _P, _P],
    "flowears_kalman_imm_update": [_I, _I, _P, _P, _P, _P, _P, ctypes.c_double, _P, _P, _P],
}


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The kernels, or ``None`` when they are not built or ``FLOWEARS_NATIVE=0``."""
    if os.environ.get("FLOWEARS_NATIVE", "1") == "0":
        return None
    spec = importlib.util.find_spec("flowears.blocks._native")
    if spec is None or not spec.origin:
        return None
    try:
        lib = ctypes.CDLL(spec.origin)
    except OSError:
        return None
    for name, args in SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int
        fn.argtypes = args
    return lib


def _address_function():
    try:
        from flowears.blocks._native import address as fast
    except ImportError:   # not built, or built before it had address(): numpy's own, slower
        return lambda a: a.ctypes.data
    return fast


#: ``address(a)``: the data pointer of C-contiguous array ``a`` for a kernel's call (``a.ctypes.data``, in a
#: twentieth of its time; not C-contiguous: an error).  ``a`` must stay alive while the kernel runs.
address = _address_function()


def check(status: int) -> None:
    """Raise if a kernel could not allocate its scratch."""
    if status != 0:
        raise MemoryError("a C kernel of the block library could not allocate its scratch")


__all__ = ["library", "check", "address", "SIGNATURES"]
