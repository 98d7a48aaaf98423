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

from ..core.blocks import (
    BlockSystem,
    Kernel,
    check_params,
    finite,
    inline_jit,
    jit,
    nonnegative,
)
from ..paper import LOAD_TORQUE_AMPLITUDE, LOAD_TORQUE_FREQUENCY

__all__ = ["REFERENCE_OUTPUTS", "REFERENCE_STEPS", "sine_reference",
           "staircase_reference", "sine_load_torque", "smoothstep",
           "SMOOTHSTEP_PEAKS", "trajectory_reference", "blend_duration"]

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


def _smoothstep_peaks():
    # max over [0, 1] of |S^(k)|, k = 1..4, from the polynomial's own
    # critical points (roots of S^(k+1)) and the ends
    poly = np.polynomial.Polynomial(_SMOOTHSTEP)
    peaks = []
    for k in range(1, 5):
        d = poly.deriv(k)
        crit = [r.real for r in d.deriv().roots()
                if abs(r.imag) < 1e-12 and 0 <= r.real <= 1] + [0.0, 1.0]
        peaks.append(float(max(abs(d(x)) for x in crit)))
    return tuple(peaks)


#: Peaks of the C4 smoothstep's derivatives 1 to 4 on [0, 1]: a step of
#: height h blended over T seconds has peak speed ``c1 h/T``, acceleration
#: ``c2 h/T^2``, jerk ``c3 h/T^3`` and snap ``c4 h/T^4``.
SMOOTHSTEP_PEAKS = _smoothstep_peaks()


def blend_duration(step, v_max=math.inf, a_max=math.inf, j_max=math.inf,
                   s_max=math.inf) -> float:
    """The shortest C4 blend of ``step`` rad within the given limits.

    ``T = max_k (c_k |step| / limit_k)^(1/k)`` with ``c_k`` of
    :data:`SMOOTHSTEP_PEAKS`: the binding limit is met with equality.

    Parameters
    ----------
    step : float
        Step height (rad).
    v_max, a_max, j_max, s_max : float, optional
        Limits on speed (rad/s), acceleration (rad/s^2), jerk (rad/s^3)
        and snap (rad/s^4), each > 0 (inf: no limit); at least one finite.

    Returns
    -------
    float
        Seconds (0 for a zero step).
    """
    limits = {"v_max": v_max, "a_max": a_max, "j_max": j_max, "s_max": s_max}
    for k, v in limits.items():
        if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                and v > 0 and not math.isnan(v)):
            raise ValueError(f"trajectory limit {k} = {v!r} must be a number "
                             "> 0 (inf: no limit)")
    if all(math.isinf(v) for v in limits.values()):
        raise ValueError("trajectory: give at least one finite limit of "
                         "v_max, a_max, j_max, s_max")
    h = abs(float(step))
    return max((c * h / lim) ** (1.0 / k) for k, (c, lim) in enumerate(
        zip(SMOOTHSTEP_PEAKS, limits.values()), start=1))


@jit
def _add_step(t, y, t0, step, rise):
    """Add to ``y`` (angle and four derivatives) a step of ``step`` at
    ``t0`` blended over ``rise`` seconds by :func:`smoothstep` (0: an ideal
    step, whose derivatives are reported as 0)."""
    if rise == 0.0:
        if t >= t0:
            y[0] += step
    else:
        tau = (t - t0) / rise
        for k in range(5):
            y[k] += step * smoothstep(tau, k) / rise ** k


#: Steps that a reference's tables hold in one compiled structure: the
#: sine, every staircase and every trajectory of up to this many steps give
#: the same kernel arguments (the tables padded), so loops that differ only
#: in their reference share one compiled module (a report runs the sine and
#: both kinds of steps on each controller). A longer staircase gets tables
#: of its own length, and its own module.
REFERENCE_STEPS = 16

# the reference's shapes, the kernel's ``ref_shape`` argument
_SINE, _STAIRCASE, _TRAJECTORY = 0.0, 1.0, 2.0


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@inline_jit
def _reference_output(t, x, u, y, ref_amplitude, ref_frequency,  # noqa: PLR0913
                      ref_rise_time, ref_shape, ref_steps, times, levels,
                      rises):
    """Every reference in one kernel, chosen by ``ref_shape``: the sine
    ``ref_amplitude sin(2 pi ref_frequency t)``; the staircase of
    ``ref_steps`` steps at ``times`` to ``levels``, each blended over
    ``ref_rise_time`` (0: ideal steps); the trajectory, step ``i`` blended
    over its own ``rises[i]``."""
    if ref_shape == _SINE:
        amp, w = ref_amplitude, 2.0 * math.pi * ref_frequency
        s, c = math.sin(w * t), math.cos(w * t)
        y[0], y[1], y[2] = amp * s, amp * w * c, -amp * w ** 2 * s
        y[3], y[4] = -amp * w ** 3 * c, amp * w ** 4 * s
    else:
        _steps_output(t, y, ref_rise_time, ref_shape, ref_steps, times,
                      levels, rises)


@jit
def _steps_output(t, y, ref_rise_time, ref_shape, ref_steps, times, levels,
                  rises):
    """The staircase's and the trajectory's outputs, in a function of its
    own: numba inlines :func:`_reference_output` into the generated code,
    and this keeps what it inlines small. Measured side by side with the
    three kernels this replaced: with both branches in one kernel, the sine
    runs were 8-12 % slower; split and inlined, 5 % on the paper's
    continuous run and 5 % faster sampled at 0.1 ms
    (``benchmarks/sampled.py --baseline``)."""
    for k in range(5):
        y[k] = 0.0
    y[0] = levels[0]
    for i in range(int(ref_steps)):
        rise = ref_rise_time if ref_shape == _STAIRCASE else rises[i]
        _add_step(t, y, times[i], levels[i + 1] - levels[i], rise)


def _reference_kernel(shape, param_names=(), times=(), levels=(0.0,),
                      rises=None, breakpoints=()):
    """The :func:`_reference_output` kernel of one shape: the arguments
    that are not the block's params are constants, the tables padded to
    :data:`REFERENCE_STEPS` steps."""
    n = len(times)
    size = max(n, REFERENCE_STEPS)

    def padded(values, length):
        out = np.zeros(length)
        out[:len(values)] = values
        return out
    constants = {"ref_amplitude": 0.0, "ref_frequency": 0.0,
                 "ref_rise_time": 0.0, "ref_shape": shape,
                 "ref_steps": float(n), "times": padded(times, size),
                 "levels": padded(levels, size + 1),
                 "rises": padded(() if rises is None else rises, size)}
    for name in param_names:
        del constants[name]
    return Kernel(output=_reference_output, param_names=tuple(param_names),
                  constants=constants, feedthrough=False,
                  breakpoints=tuple(breakpoints))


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
    kernel = _reference_kernel(_SINE, param_names=tuple(specs))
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
    kernel = _reference_kernel(_STAIRCASE, ("ref_rise_time",), times, levels,
                               breakpoints=sorted(breaks))
    return BlockSystem(kernel, params=values, param_specs=specs, inputs=[],
                       outputs=REFERENCE_OUTPUTS, name=name)


def trajectory_reference(times, levels, *, v_max=math.inf, a_max=math.inf,
                         j_max=math.inf, s_max=math.inf,
                         name: str = "reference") -> BlockSystem:
    """A staircase of set points as a drive's trajectory generator makes it.

    Each step ``levels[i-1] -> levels[i]`` starts at ``times[i-1]`` and is
    the C4 smoothstep of its own duration :func:`blend_duration`: the
    shortest one whose speed, acceleration, jerk and snap stay within the
    limits (the binding one met with equality), so a large step takes
    longer than a small one, as in a real drive's profile generator. The
    output's four derivatives are exact and continuous, which is what the
    SMC's differentiators (the second SMD follows ``u_l''``, which carries
    the reference's fourth derivative) and the flatness feedforward need.

    To stay within the drive's torque, size the acceleration from it: the
    rigid inertia needs ``(J_m + J_l) a`` (0.185 kg m^2 here), e.g. ``a_max
    = 0.5 T_max / (J_m + J_l)`` leaves half the torque for the load and the
    feedback; bound the snap by the SMDs' range (``k_o pi/2``).

    Parameters
    ----------
    times : sequence of float
        Increasing start times of the steps (s).
    levels : sequence of float
        ``len(times) + 1`` set points (rad).
    v_max, a_max, j_max, s_max : float, optional
        Limits (rad/s, rad/s^2, rad/s^3, rad/s^4); at least one finite.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        No inputs; outputs :data:`REFERENCE_OUTPUTS`; breakpoints at every
        blend's start and end.

    Raises
    ------
    ValueError
        For a bad limit, or a step whose blend would run into the next one
        (naming both times and the duration it needs).
    """
    times = np.asarray(times, dtype=float).ravel()
    levels = np.asarray(levels, dtype=float).ravel()
    staircase_reference(times, levels)               # the same checks
    rises = np.array([blend_duration(b - a, v_max, a_max, j_max, s_max)
                      for a, b in zip(levels[:-1], levels[1:])])
    ends = times + rises
    for i in range(times.size - 1):
        if ends[i] > times[i + 1]:
            raise ValueError(
                f"trajectory: the step at t = {times[i]:g} s needs "
                f"{rises[i]:.4g} s within the limits, but the next starts at "
                f"{times[i + 1]:g} s; space the steps or raise the limits")
    kernel = _reference_kernel(
        _TRAJECTORY, (), times, levels, rises,
        breakpoints=sorted(set(times.tolist()) | set(ends.tolist())))
    return BlockSystem(kernel, params={}, param_specs={}, inputs=[],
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


