"""Source blocks: references and load torques, evaluated exactly in time.

A source is a static block with no inputs whose output is a closed-form
function of time. Inside an ``interconnect`` python-control evaluates it at
every solver time, and the compiled engine calls the same kernel, so neither
engine interpolates a sampled signal. Every reference gives the angle and its
first four derivatives (the flatness-based feedforward of the baselines needs
all of them; the SMC uses two).
"""

from __future__ import annotations

import math

import numpy as np

from ._blocks import (
    BlockSystem,
    Kernel,
    check_params,
    finite,
    jit,
    nonnegative,
)
from .paper import LOAD_TORQUE_AMPLITUDE, LOAD_TORQUE_FREQUENCY

__all__ = ["REFERENCE_OUTPUTS", "sine_reference", "staircase_reference",
           "sine_load_torque", "smoothstep"]

#: Outputs of every reference block: the angle and its first four
#: derivatives.
REFERENCE_OUTPUTS = ["theta_ref", "theta_ref_dot", "theta_ref_ddot",
                     "theta_ref_d3", "theta_ref_d4"]

# Coefficients of the C4 "smoothstep" S(tau) = tau^5 (126 - 420 tau + 540
# tau^2 - 315 tau^3 + 70 tau^4): S(0) = 0, S(1) = 1 and derivatives 1..4 zero
# at both ends, so a staircase blended by it has four continuous derivatives.
_SMOOTHSTEP = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], float)


@jit
def smoothstep(tau, order):
    """``order``-th derivative of the C4 smoothstep at ``tau`` (0 outside)."""
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return 1.0 if order == 0 else 0.0
    total = 0.0
    for k in range(order, 10):
        c = _SMOOTHSTEP[k]
        for j in range(order):
            c *= k - j
        total += c * tau ** (k - order)
    return total


@jit
def _sine_reference_output(t, x, u, y, ref_amplitude, ref_frequency):
    amp, w = ref_amplitude, 2.0 * math.pi * ref_frequency
    s, c = math.sin(w * t), math.cos(w * t)
    y[0], y[1], y[2] = amp * s, amp * w * c, -amp * w ** 2 * s
    y[3], y[4] = -amp * w ** 3 * c, amp * w ** 4 * s


@jit
def _staircase_output(t, x, u, y, ref_rise_time, times, levels):
    rise = ref_rise_time
    for k in range(5):
        y[k] = 0.0
    y[0] = levels[0]
    for i in range(times.size):
        step = levels[i + 1] - levels[i]
        if rise == 0.0:
            if t >= times[i]:
                y[0] += step
        else:
            tau = (t - times[i]) / rise
            for k in range(5):
                y[k] += step * smoothstep(tau, k) / rise ** k


@jit
def _sine_load_output(t, x, u, y, T_L_amplitude, T_L_frequency):
    y[0] = T_L_amplitude * math.sin(2.0 * math.pi * T_L_frequency * t)


def sine_reference(amplitude: float = 1.0, frequency: float = 1.0,
                   name: str = "reference") -> BlockSystem:
    """Reference ``theta_ref = amplitude sin(2 pi frequency t)``.

    Parameters
    ----------
    amplitude : float, optional
        rad; python-control parameter ``ref_amplitude``.
    frequency : float, optional
        Hz; python-control parameter ``ref_frequency``.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        No inputs; outputs :data:`REFERENCE_OUTPUTS` (the angle and its
        first four derivatives, exact).
    """
    specs = {"ref_amplitude": finite("rad", "reference amplitude"),
             "ref_frequency": nonnegative("Hz", "reference frequency")}
    values = check_params({"ref_amplitude": amplitude,
                           "ref_frequency": frequency}, specs, where=name)
    kernel = Kernel(output=_sine_reference_output,
                    param_names=tuple(specs), feedthrough=False)
    return BlockSystem(kernel, params=values, param_specs=specs, inputs=[],
                       outputs=REFERENCE_OUTPUTS, name=name)


def staircase_reference(times, levels, rise_time: float = 0.0,
                        name: str = "reference") -> BlockSystem:
    """Piecewise-constant reference, optionally blended smoothly.

    Parameters
    ----------
    times : sequence of float
        Increasing switching times ``t_1 < ... < t_n`` (s).
    levels : sequence of float
        ``n + 1`` levels (rad): ``levels[0]`` before ``t_1``, ``levels[i]``
        from ``t_i`` on.
    rise_time : float, optional
        0 (default) for ideal steps, whose derivatives are impulses the
        block cannot output: it reports them as 0, so a controller using
        ``theta_ref_dot`` sees only the jump of the angle. A positive value
        replaces each step by the C4 smoothstep :func:`smoothstep` of that
        duration starting at ``t_i`` (python-control parameter
        ``ref_rise_time``), with exact derivatives up to the fourth.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        No inputs; outputs :data:`REFERENCE_OUTPUTS`. Its kernel lists the
        switching times (and the blends' ends) as breakpoints, where both
        engines restart the integrator.
    """
    times = np.asarray(times, dtype=float).ravel()
    levels = np.asarray(levels, dtype=float).ravel()
    if levels.size != times.size + 1:
        raise ValueError(f"staircase: {levels.size} levels for {times.size} "
                         f"switching times; need exactly "
                         f"{times.size + 1} levels")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(levels))):
        raise ValueError("staircase: times and levels must be finite")
    if np.any(np.diff(times) <= 0):
        raise ValueError(f"staircase: times {times.tolist()} must be "
                         "strictly increasing")
    spec = nonnegative("s", "staircase rise time ref_rise_time")
    specs = {"ref_rise_time": spec}
    values = check_params({"ref_rise_time": rise_time}, specs, where=name)
    rise = values["ref_rise_time"]
    breaks = set(times.tolist())
    if rise > 0:
        breaks |= set((times + rise).tolist())
    kernel = Kernel(output=_staircase_output, param_names=("ref_rise_time",),
                    constants={"times": times, "levels": levels},
                    feedthrough=False, breakpoints=tuple(sorted(breaks)))
    return BlockSystem(kernel, params=values, param_specs=specs, inputs=[],
                       outputs=REFERENCE_OUTPUTS, name=name)


def sine_load_torque(amplitude: float = LOAD_TORQUE_AMPLITUDE,
                     frequency: float = LOAD_TORQUE_FREQUENCY,
                     name: str = "load_torque") -> BlockSystem:
    """Load torque ``T_L = amplitude sin(2 pi frequency t)`` (Section V).

    Parameters
    ----------
    amplitude : float, optional
        N m; python-control parameter ``T_L_amplitude``.
    frequency : float, optional
        Hz; python-control parameter ``T_L_frequency``.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        No inputs; output ``T_L``.
    """
    specs = {"T_L_amplitude": finite("N m", "load torque amplitude"),
             "T_L_frequency": nonnegative("Hz", "load torque frequency")}
    values = check_params({"T_L_amplitude": amplitude,
                           "T_L_frequency": frequency}, specs, where=name)
    kernel = Kernel(output=_sine_load_output, param_names=tuple(specs),
                    feedthrough=False)
    return BlockSystem(kernel, params=values, param_specs=specs, inputs=[],
                       outputs=["T_L"], name=name)


