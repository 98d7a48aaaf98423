"""CyRK's C++ integrators through their C API, with named arguments.

The compiled engine calls ``numba_cysolve_ivp``, the C entry point that
``CyRK.nbsolve2_ivp`` wraps, from Python through ctypes: that entry releases
the GIL (batches run on threads) and, unlike ``nbsolve2_ivp``, needs no
numba compilation per process. :data:`C_SIGNATURE` is the signature this
module binds to; :func:`check_signature` compares it with the installed
CyRK's, and a test runs it, so a CyRK release that changes the call fails
loudly instead of corrupting memory.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from .structure import EngineError

__all__ = ["C_SIGNATURE", "METHODS", "Solution", "check_signature", "solve",
           "status_message"]

#: Integration methods, the same algorithms as scipy's ``solve_ivp``.
METHODS = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")

#: ``numba_cysolve_ivp``'s C signature (CyRK 0.19.4 to 0.20): argument name
#: and ctypes type, in order, then the return type.
C_SIGNATURE = (
    ("diffeq_ptr", ctypes.c_void_p), ("t_start", ctypes.c_double),
    ("t_end", ctypes.c_double), ("y0_ptr", ctypes.c_void_p),
    ("y0_len", ctypes.c_size_t), ("integration_method_int", ctypes.c_int),
    ("expected_size", ctypes.c_size_t), ("num_extra", ctypes.c_size_t),
    ("args_ptr", ctypes.c_void_p), ("args_len", ctypes.c_size_t),
    ("max_num_steps", ctypes.c_size_t), ("max_ram_MB", ctypes.c_size_t),
    ("capture_dense_output", ctypes.c_bool), ("t_eval_ptr", ctypes.c_void_p),
    ("t_eval_len", ctypes.c_size_t), ("pre_eval_func", ctypes.c_void_p),
    ("events_ptr", ctypes.c_void_p), ("events_len", ctypes.c_size_t),
    ("rtols_ptr", ctypes.c_void_p), ("rtols_len", ctypes.c_size_t),
    ("atols_ptr", ctypes.c_void_p), ("atols_len", ctypes.c_size_t),
    ("max_step", ctypes.c_double), ("first_step", ctypes.c_double),
    ("force_retain_solver", ctypes.c_bool),
)
C_RESTYPE = ctypes.c_void_p

_API = None


def _api():
    """CyRK's numba solver module (imported once, checked once)."""
    global _API
    if _API is None:
        import CyRK.nb.numba_solver as ns
        from CyRK.cy.pyhelpers import find_ode_method_int
        check_signature(ns.solve_func_sig)
        _API = (ns, find_ode_method_int)
    return _API


def check_signature(functype) -> None:
    """Raise ``EngineError`` unless ``functype`` (a ctypes ``CFUNCTYPE``)
    has exactly :data:`C_SIGNATURE`."""
    got = tuple(functype._argtypes_)
    want = tuple(t for _, t in C_SIGNATURE)
    if got != want or functype._restype_ is not C_RESTYPE:
        raise EngineError(
            "the installed CyRK's numba_cysolve_ivp has another C signature "
            f"({len(got)} arguments) than the one twomass_ctrl binds to "
            f"({len(want)}); install a CyRK the pyproject allows")


def status_message(status: int) -> str:
    """CyRK's text for a status code, e.g. -52: the step limit."""
    ns, _ = _api()
    try:
        text = str(ns.get_status_message_str(int(status)))
    except Exception:                        # pragma: no cover
        text = ""
    return f"{text} (CyRK status {status})" if text else \
        f"CyRK status {status}"


@dataclass
class Solution:
    """What one call of the solver returned (copied out of CyRK)."""

    t: np.ndarray            # the times reached, (n,)
    y: np.ndarray            # the states, one row per time, (n, ny)
    success: bool
    status: int
    steps: int
    args: np.ndarray | None = None   # the args as the solver left them

    @property
    def message(self) -> str:
        return status_message(self.status)


# PLR0913: CyRK's C entry, argument for argument
def solve(rhs_address: int, t_start: float, t_end: float, y0, args, *,  # noqa: PLR0913
          method: str, rtol: float, atol: float, t_eval, max_steps: int = 0,
          max_ram_mb: int = 2000, max_step: float = math.inf,
          first_step: float = 0.0, return_args: bool = False) -> Solution:
    """Integrate ``dy/dt = f(t, y, args)`` from ``t_start`` to ``t_end``.

    Parameters
    ----------
    rhs_address : int
        Address of a numba ``cfunc`` ``void(double* dy, double t, double* y,
        double* args)``.
    t_start, t_end : float
        Interval.
    y0 : array_like
        Initial state.
    args : ndarray of float64
        Passed to the right-hand side as its ``args`` pointer.
    method : str
        One of :data:`METHODS`.
    rtol : float
        Relative tolerance.
    atol : float or ndarray
        Absolute tolerance, one for every state or one per state.
    t_eval : ndarray
        Output times (dense output evaluated there).
    max_steps : int, optional
        Step limit; 0 for CyRK's default.
    max_ram_mb, max_step, first_step
        CyRK's limits and step controls.
    return_args : bool, optional
        Copy the solver's own copy of ``args`` back (a right-hand side may
        write into it, e.g. to count its calls).

    Returns
    -------
    Solution
    """
    ns, method_int = _api()
    y0 = np.ascontiguousarray(y0, dtype=float)
    args = np.ascontiguousarray(args, dtype=float)
    t_eval = np.ascontiguousarray(t_eval, dtype=float)
    rt = np.array([rtol], dtype=float)
    at = np.ascontiguousarray(np.atleast_1d(atol), dtype=float)
    if at.size not in (1, y0.size):
        raise EngineError(f"atol has {at.size} values for {y0.size} "
                          "states")
    kw = {"diffeq_ptr": rhs_address, "t_start": float(t_start),
          "t_end": float(t_end), "y0_ptr": y0.ctypes.data,
          "y0_len": y0.size, "integration_method_int": method_int(method),
          "expected_size": 0, "num_extra": 0, "args_ptr": args.ctypes.data,
          "args_len": args.size * 8, "max_num_steps": int(max_steps),
          "max_ram_MB": int(max_ram_mb), "capture_dense_output": False,
          "t_eval_ptr": t_eval.ctypes.data, "t_eval_len": t_eval.size,
          "pre_eval_func": None, "events_ptr": None, "events_len": 0,
          "rtols_ptr": rt.ctypes.data, "rtols_len": 1,
          "atols_ptr": at.ctypes.data, "atols_len": at.size,
          "max_step": ns.MAX_SIZE if math.isinf(max_step) else
          float(max_step), "first_step": float(first_step),
          "force_retain_solver": True}
    ptr = ns.c_numba_cysolve_ivp(*(kw[name] for name, _ in C_SIGNATURE))
    try:
        ok = bool(ns.c_get_success(ptr))
        n, ny = ns.c_get_size(ptr), ns.c_get_num_dy(ptr)
        t = np.ctypeslib.as_array(ns.c_get_t_ptr(ptr), (n,)).copy() \
            if n else np.zeros(0)
        y = np.ctypeslib.as_array(ns.c_get_y_ptr(ptr), (n, ny))[
            :, :y0.size].copy() if n else np.zeros((0, y0.size))
        status = int(ns.c_get_status(ptr))
        steps = int(ns.c_get_steps(ptr))
        out_args = np.ctypeslib.as_array(ctypes.cast(
            ns.c_get_args_ptr(ptr), ctypes.POINTER(ctypes.c_double)),
            (args.size,)).copy() if return_args and args.size else None
    finally:
        ns.c_free(ptr)
    return Solution(t, y, ok, status, steps, out_args)
