"""The drive a controller runs on: sample period, sensors, actuator.

:class:`DriveSpec` describes the implementation: the controller's sample
period and computation delay, the two position encoders (counts per
revolution, seeded measurement noise), how speeds are estimated from them,
and the torque actuator (limit, slew rate, torque-loop lag). Each effect is
a block of its own (:func:`encoder`, :func:`speed_estimator`,
:func:`actuator`, and :func:`twomass_ctrl.core.sampled.sampled` for the controller), and
:func:`implement` wires them around any controller's blocks, so the SMC
and the baselines run on the same drive. The loop factories
(:func:`twomass_ctrl.control.smc_loop.smc_loop`,
:func:`twomass_ctrl.control.pid.pid_loop`,
:func:`twomass_ctrl.control.rrc.rrc_loop`,
:func:`twomass_ctrl.control.statefb.statefb_loop`) take ``drive=``, the one
home of the sample period, the delay and the torque limit.

The encoders are static blocks that the sampled controller reads at its
samples only (so the solver never integrates across a quantisation step);
a drive with encoders therefore needs a sample period.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..core.blocks import BlockSystem, Kernel, ParamSpec, is_number, jit
from ..core.sampled import SampledSystem, check_delay, check_period, lowpass_step
from ..core.sampled import sampled as sample_block

__all__ = ["DriveSpec", "DEFAULT_T_MAX", "REPORT_DRIVE", "REFERENCE_DRIVE",
           "encoder",
           "speed_estimator", "actuator", "implement", "resolve_drive",
           "torque_limit", "gaussian_noise", "quantise", "saturate",
           "TORQUE_LIMIT_SPEC", "torque_rate", "speed_estimate"]

_TWO_PI = 2.0 * math.pi


# ------------------------------------------------------------- equations
@jit
def _mix(z):
    """splitmix64's finaliser (Steele, Lea and Flood 2014): a 64-bit hash."""
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@jit
def gaussian_noise(seed, channel, k):
    """Standard normal sample number ``k`` of stream ``(seed, channel)``.

    A counter-based generator (splitmix64 hash of seed, channel and sample
    number, then Box-Muller): the same numbers on both engines, run after
    run, and independent of how often or in which order they are asked for.
    """
    h = _mix(_mix(np.uint64(seed) * np.uint64(2654435761) +
                  np.uint64(channel)) ^ np.uint64(k))
    h2 = _mix(h)
    u1 = (float(h >> np.uint64(11)) + 0.5) * 2.0 ** -53
    u2 = float(h2 >> np.uint64(11)) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


@jit
def quantise(theta, counts):
    """An encoder's reading of angle ``theta`` (rad) with ``counts`` counts
    per revolution: the nearest count (error within half a count,
    ``pi/counts``); ``counts = 0`` reads exactly."""
    if counts <= 0:
        return theta
    q = _TWO_PI / counts
    n = theta / q
    # beyond 2**52 counts every float is a whole number already; and
    # numba's math.floor returns an int64, which would wrap beyond 2**63
    # (quantise(1e300, 4096) read -1.4e16)
    if abs(n) < 4503599627370496.0:
        n = math.floor(n + 0.5)
    return q * n


@jit
def speed_estimate(theta, theta_prev, w_prev, primed, tau, Ts):
    """Speed from two successive encoder readings: the backward difference
    ``(theta - theta_prev)/Ts``, through a first-order filter of time
    constant ``tau`` stepped exactly (none for ``tau = 0``). Before the
    first reading (``primed = 0``) the difference is taken as 0."""
    raw = (theta - theta_prev) / Ts if primed > 0.5 else 0.0
    if tau <= 0 or Ts >= 40.0 * tau:
        # no filter, or one that settles within the sample (exp(-Ts/tau)
        # < 5e-18): its exact step is raw itself, where the rate
        # (raw - w)/tau of a tiny tau (1e-320 s) would overflow to inf
        return raw
    return lowpass_step(w_prev, (raw - w_prev) / tau, tau, Ts)


#: The range of a torque limit ``T_max`` (N m, ``inf``: none), the one spec
#: of every controller's ``T_max`` parameter.
TORQUE_LIMIT_SPEC = ParamSpec(0.0, math.inf, True, False, "N m",
                              "motor torque limit T_max (inf: none)")


@jit
def saturate(T, T_max):
    """``T`` limited to ``[-T_max, T_max]``: the torque limit, the one
    home of the rule for every controller's own limit and the actuator's
    (``T_max = inf``: no limit)."""
    return min(T_max, max(-T_max, T))


@jit
def torque_rate(T_cmd, T_a, T_max, slew_rate, tau):
    """Rate of the delivered torque ``T_a`` of a torque (current) loop: a
    first-order lag ``tau`` towards the limited command ``sat(T_cmd,
    T_max)``, its rate limited to ``+-slew_rate`` (the inverter's voltage
    limit on di/dt)."""
    target = saturate(T_cmd, T_max)
    rate = (target - T_a) / tau
    return saturate(rate, slew_rate)


# --------------------------------------------------------------- kernels
# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _encoder_output(t, x, u, y, counts, noise_std, seed, channel, Ts):  # noqa: PLR0913
    theta = u[0]
    if noise_std > 0:
        k = math.floor(t / Ts + 0.5)
        theta += noise_std * gaussian_noise(int(seed), int(channel),
                                            int(k))
    y[0] = quantise(theta, counts)


@jit
def _speed_output(t, x, u, y, tau, Ts):
    y[0] = speed_estimate(u[0], x[0], x[1], x[2], tau, Ts)


@jit
def _speed_step(t, x, u, xn, tau, Ts):
    xn[1] = speed_estimate(u[0], x[0], x[1], x[2], tau, Ts)
    xn[0] = u[0]
    xn[2] = 1.0


@jit
def _saturation_output(t, x, u, y, T_max, slew_rate, tau):
    y[0] = saturate(u[0], T_max)


@jit
def _lag_output(t, x, u, y, T_max, slew_rate, tau):
    y[0] = x[0]


@jit
def _lag_update(t, x, u, dx, T_max, slew_rate, tau):
    dx[0] = torque_rate(u[0], x[0], T_max, slew_rate, tau)


# ---------------------------------------------------------------- blocks
#: Largest encoder count, noise seed and channel accepted: the kernels get
#: them as float64 constants, which hold every whole number up to 2**53
#: exactly; beyond it two seeds would round to the same noise stream (and
#: a count to another count), and an int beyond a float's range would not
#: convert at all.
MAX_WHOLE = 2 ** 53


def _as_float(value):
    """``float(value)`` for a real number; None for anything else (a
    bool, a string, None, an int too large for a float)."""
    if not is_number(value):
        return None
    try:
        return float(value)
    except OverflowError:
        return None


def _check_nonneg(name, value, unit, allow_inf=False):
    v = _as_float(value)
    ok = v is not None and v >= 0 and (
        math.isfinite(v) or (allow_inf and v == math.inf))
    if not ok:
        rng = "[0, inf]" if allow_inf else "[0, inf)"
        raise ValueError(f"{name} = {value!r} must lie in {rng} {unit}"
                         .rstrip())
    return v


#: Largest encoder noise accepted (rad per sample): a standard deviation
#: of a whole revolution leaves nothing of the angle in the reading, so a
#: larger one is a mistake (and near 1e308 the noisy angle overflows).
MAX_NOISE_STD = 2 * math.pi


def _check_noise(value):
    v = _check_nonneg("noise_std", value, "rad")
    if v > MAX_NOISE_STD:
        raise ValueError(f"noise_std = {value!r} must lie in [0, 2 pi] rad "
                         "(a standard deviation of a revolution per sample "
                         "reads nothing of the angle)")
    return v


def _check_whole(name, value, low, note=""):
    """``value`` as an int in ``[low, MAX_WHOLE]``, or ``ValueError``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, np.integer)) or not low <= value <= MAX_WHOLE:
        raise ValueError(f"{name} = {value!r} must be a whole number in "
                         f"[{low}, 2**53]{note}")
    return int(value)


def _check_counts(counts, name="encoder_counts"):
    if counts is None:
        return 0
    return _check_whole(name, counts, 1, " of counts per revolution (or "
                        "None: exact angles)")


def _check_signal(name, value, optional=False):
    """A signal or system name: a non-empty str (or None if optional)."""
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value:
        raise ValueError(f"{name} = {value!r} must be a non-empty str (a "
                         "signal or system name)")
    return value


def encoder(signal: str = "theta_l", counts: int | None = None, *,
            noise_std: float = 0.0, seed: int = 0, channel: int = 0,
            Ts: float | None = None, name: str | None = None
            ) -> BlockSystem:
    """A position encoder: the angle quantised, with seeded noise.

    Parameters
    ----------
    signal : str, optional
        The angle it reads; its output is ``<signal>_meas``.
    counts : int, optional
        Counts per revolution (None: exact angles).
    noise_std : float, optional
        Standard deviation (rad, at most 2 pi) of white noise added before
        quantisation, one value per sample period ``Ts`` (needs ``Ts``).
    seed, channel : int, optional
        The noise stream (:func:`gaussian_noise`), 0 to 2**53 each.
    Ts : float, optional
        The period of the noise samples (the controller's).
    name : str, optional
        System name (default ``'encoder_<signal>'``).

    Returns
    -------
    BlockSystem
        Static, input ``signal``, output ``<signal>_meas``.
    """
    signal = _check_signal("signal", signal)
    name = _check_signal("name", name, optional=True)
    counts = _check_counts(counts, "counts")
    noise_std = _check_noise(noise_std)
    if noise_std > 0 and Ts is None:
        raise ValueError("noise_std > 0 needs the sample period Ts of the "
                         "noise")
    seed = _check_whole("seed", seed, 0, " (the noise stream)")
    channel = _check_whole("channel", channel, 0, " (the noise stream)")
    Ts = check_period(Ts) if Ts is not None else 1.0
    kernel = Kernel(output=_encoder_output, constants={
        "counts": float(counts), "noise_std": noise_std, "seed": float(seed),
        "channel": float(channel), "Ts": Ts}, feedthrough=True)
    return BlockSystem(kernel, params={}, param_specs={}, inputs=[signal],
                       outputs=[f"{signal}_meas"],
                       name=name or f"encoder_{signal}")


def speed_estimator(signal: str, Ts: float, tau: float = 0.0, *,
                    output: str | None = None, name: str | None = None
                    ) -> SampledSystem:
    """Speed estimated from a sampled encoder reading.

    Parameters
    ----------
    signal : str
        The measured angle it differentiates (e.g. ``'theta_l_meas'``).
    Ts : float
        Sample period (s).
    tau : float, optional
        Time constant of its first-order filter (s, 0: none).
    output : str, optional
        Output name (default: ``signal`` with ``theta`` replaced by
        ``omega``).
    name : str, optional
        System name.

    Returns
    -------
    SampledSystem
        States ``theta_prev``, ``omega_f``, ``primed``; output the speed
        estimate :func:`speed_estimate`.
    """
    signal = _check_signal("signal", signal)
    output = _check_signal("output", output, optional=True)
    name = _check_signal("name", name, optional=True)
    Ts = check_period(Ts)
    tau = _check_nonneg("tau", tau, "s")
    output = output or signal.replace("theta", "omega", 1)
    kernel = Kernel(output=_speed_output, update=_speed_step,
                    constants={"tau": tau, "Ts": Ts}, feedthrough=True)
    doc = ("backward difference of successive readings" +
           (f", first-order filter tau = {tau:g} s" if tau else ""))
    return SampledSystem(kernel, Ts, rule="discrete", params={},
                         param_specs={}, inputs=[signal], outputs=[output],
                         states=["theta_prev", "omega_f", "primed"],
                         name=name or f"speed_{output}", rule_doc=doc)


def _check_actuator(T_max, slew_rate, tau, tau_name):
    """The actuator's constants as floats, or ``ValueError`` naming the
    argument (``tau_name``: ``'tau'`` of :func:`actuator`,
    ``'tau_torque'`` of :class:`DriveSpec`)."""
    out = {}
    for key, v in (("T_max", T_max), ("slew_rate", slew_rate)):
        f = _as_float(v)
        if f is None or not f > 0:           # NaN fails the comparison
            raise ValueError(f"{key} = {v!r} must lie in (0, inf]")
        out[key] = f
    out["tau"] = _check_nonneg(tau_name, tau, "s")
    if out["tau"] == 0 and out["slew_rate"] != math.inf:
        raise ValueError(f"slew_rate = {slew_rate!r} acts through the torque"
                         f" loop's lag: give {tau_name} > 0 s with it")
    return out


def actuator(T_max: float = math.inf, slew_rate: float = math.inf,
             tau: float = 0.0, *, command: str = "T_m_cmd",
             output: str = "T_m", name: str = "actuator") -> BlockSystem:
    """The torque actuator: limit, slew rate and torque-loop lag.

    Parameters
    ----------
    T_max : float, optional
        Torque limit (N m, > 0; inf: none).
    slew_rate : float, optional
        Largest rate of the delivered torque (N m/s, > 0; inf: none). It
        acts through the lag, so it needs ``tau > 0``.
    tau : float, optional
        Time constant of the torque (current) loop (s, 0: instantaneous).
    command, output : str, optional
        Signal names of the commanded and the delivered torque.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        Static saturation for ``tau = 0``, else one state ``T_a`` with
        rate :func:`torque_rate`.
    """
    for key, v in (("command", command), ("output", output),
                   ("name", name)):
        _check_signal(key, v, optional=key == "name")
    consts = _check_actuator(T_max, slew_rate, tau, "tau")
    tau = consts["tau"]
    if tau == 0:
        kernel = Kernel(output=_saturation_output, constants=consts,
                        feedthrough=True)
        states = ()
    else:
        kernel = Kernel(output=_lag_output, update=_lag_update,
                        constants=consts, feedthrough=False)
        states = ("T_a",)
    return BlockSystem(kernel, params={}, param_specs={}, inputs=[command],
                       outputs=[output], states=states, name=name)


# ------------------------------------------------------------ the drive
#: Torque limit of the comparison's default drive (N m).
#:
#: Reasoning, for the paper's motor inertia J_m = 0.02 kg m^2 (Table 2):
#: industrial permanent-magnet servo motors are sized by their peak torque
#: over rotor inertia, the bare rotor's peak acceleration, which for
#: motors of this inertia class (flange about 100-140 mm) lies between
#: about 5e3 and 2e4 rad/s^2, and their peak torque is about three times
#: the stall torque. 100 N m is the low end: 5,000 rad/s^2 on J_m, i.e. a
#: motor with about 33 N m stall torque. No motor datasheet was reachable
#: when this was written (the figures are those of the motor sizing guides
#: of the servo makers, as remembered by the author), so the number is an
#: assumption stated, not a citation: change it with ``--T-max`` or
#: ``DriveSpec(T_max=...)``. It is also the limit the first tuned SMC
#: preset was searched under, and the one every shipped design was searched
#: under (:data:`twomass_ctrl.design.search.DESIGN_T_MAX`).
DEFAULT_T_MAX = 100.0


@dataclass(frozen=True)
class DriveSpec:
    """How a controller is implemented on the drive.

    Parameters
    ----------
    Ts : float, optional
        Controller sample period (s); None: continuous time (the ideal
        loop of the paper).
    delay : int, optional
        Computation delay in whole samples (needs ``Ts``), 0 to
        :data:`twomass_ctrl.core.sampled.MAX_DELAY` (16 samples: a longer one
        is no drive's, and its delay line would cost minutes of
        compilation; the constant's note says why). The first ``delay``
        samples apply zero torque command (the delay line starts empty),
        so a run no longer than ``delay * Ts`` never sees the controller.
    encoder_counts : int, optional
        Counts per revolution of both encoders, 1 to 2**53 (None: exact
        angles). With encoders the controller reads quantised angles and
        estimated speeds (:func:`speed_estimator`), never the exact ones.
    motor_encoder_counts : int, optional
        The motor encoder's counts per revolution where it differs from
        the load's (None: ``encoder_counts``; needs ``encoder_counts``).
    noise_std : float, optional
        Encoder noise (rad per sample, at most 2 pi), seeded by ``seed``.
    seed : int, optional
        Noise seed, 0 to 2**53 (the load encoder is channel 0, the
        motor's 1).
    speed_filter : float, optional
        Time constant (s) of the speed estimators' filter.
    T_max : float, optional
        Actuator torque limit (N m).
    slew_rate : float, optional
        Actuator slew-rate limit (N m/s; needs ``tau_torque``).
    tau_torque : float, optional
        Torque-loop time constant (s).
    """

    Ts: float | None = None
    delay: int = 0
    encoder_counts: int | None = None
    motor_encoder_counts: int | None = None
    noise_std: float = 0.0
    seed: int = 0
    speed_filter: float = 5e-4
    T_max: float = math.inf
    slew_rate: float = math.inf
    tau_torque: float = 0.0

    def __post_init__(self):
        if self.Ts is not None:
            check_period(self.Ts)
        check_delay(self.delay)
        _check_counts(self.encoder_counts)
        _check_counts(self.motor_encoder_counts, "motor_encoder_counts")
        if self.motor_encoder_counts is not None and \
                self.encoder_counts is None:
            raise ValueError("motor_encoder_counts = "
                             f"{self.motor_encoder_counts!r} needs "
                             "encoder_counts (the load's) too")
        # checked even without noise: a spec is valid or refused whole,
        # not once its noise is switched on
        _check_whole("seed", self.seed, 0, " (the noise stream)")
        _check_noise(self.noise_std)
        _check_nonneg("speed_filter", self.speed_filter, "s")
        if self.Ts is None:
            for key, off in (("delay", self.delay == 0),
                             ("encoder_counts", self.encoder_counts is None),
                             ("noise_std", self.noise_std == 0)):
                if not off:
                    raise ValueError(
                        f"{key} = {getattr(self, key)!r} needs a sample "
                        "period: give Ts (the controller reads its sensors "
                        "at its samples)")
        # the actuator's own checks, named as this spec's fields
        _check_actuator(self.T_max, self.slew_rate, self.tau_torque,
                        "tau_torque")

    @property
    def ideal(self) -> bool:
        """No effect at all: the continuous loop of the paper."""
        return self == DriveSpec()

    @property
    def sensors(self) -> bool:
        """Whether the controller reads encoders instead of exact states."""
        return self.encoder_counts is not None or self.noise_std > 0

    def counts(self, angle: str) -> int | None:
        """Counts per revolution of the encoder on ``angle``
        (``'theta_l'`` or ``'theta_m'``); None: exact."""
        if angle == "theta_m" and self.motor_encoder_counts is not None:
            return self.motor_encoder_counts
        return self.encoder_counts

    @property
    def has_actuator(self) -> bool:
        return (self.T_max != math.inf or self.slew_rate != math.inf or
                self.tau_torque > 0)

    def describe(self) -> str:
        """One line naming every effect that is on."""
        if self.ideal:
            return "ideal: continuous time, exact states, unlimited torque"
        parts = ["continuous time" if self.Ts is None else
                 f"Ts = {self.Ts:g} s"]
        if self.encoder_counts is None and not self.noise_std:
            parts.append("exact states")
        if self.delay:
            parts.append(f"{self.delay}-sample delay")
        if self.motor_encoder_counts not in (None, self.encoder_counts):
            parts.append(f"{self.encoder_counts}-count load and "
                         f"{self.motor_encoder_counts}-count motor encoders")
        elif self.encoder_counts is not None:
            parts.append(f"{self.encoder_counts}-count encoders")
        if self.noise_std:
            parts.append(f"noise {self.noise_std:g} rad (seed {self.seed})")
        if self.T_max != math.inf:
            parts.append(f"T_max = {self.T_max:g} N m")
        if self.slew_rate != math.inf:
            parts.append(f"slew {self.slew_rate:g} N m/s")
        if self.tau_torque:
            parts.append(f"torque lag {self.tau_torque:g} s")
        return ", ".join(parts)


def _renamed(block, inputs=None, outputs=None):
    """A copy of ``block`` with some signals renamed (``{old: new}``)."""
    if not inputs and not outputs:
        return block
    new = copy.copy(block)
    kw = {}
    if inputs and set(inputs) & set(block.input_labels):
        kw["inputs"] = [inputs.get(u, u) for u in block.input_labels]
    if outputs and set(outputs) & set(block.output_labels):
        kw["outputs"] = [outputs.get(y, y) for y in block.output_labels]
    if not kw:
        return block
    new.update_names(**kw)
    return new


#: The exact states a controller may read, and the encoder each comes from.
_MEASURED = {"theta_l": ("theta_l", 0), "omega_l": ("theta_l", 0),
             "theta_m": ("theta_m", 1), "omega_m": ("theta_m", 1)}


def implement(controller_blocks, drive: DriveSpec | None, *,
              command: str = "T_m"):
    """A controller's blocks as implemented on ``drive``.

    Parameters
    ----------
    controller_blocks : list of IO systems
        The continuous controller (everything but the plant and the
        probes), reading ``theta_l``, ``omega_l``, ``theta_m``,
        ``omega_m`` and producing ``command``.
    drive : DriveSpec or None
        None or an ideal spec returns the blocks unchanged.
    command : str, optional
        The plant's torque input.

    Returns
    -------
    blocks : list
        Controller, sensor and actuator blocks, to interconnect with the
        plant: the controller reads ``<signal>_meas`` where the sensors
        replace a signal, and commands ``T_m_cmd`` where an actuator sits
        before the plant.
    notes : list of str
        What the controller reads instead of the exact states, and how
        each block was discretised.
    """
    if drive is not None and not isinstance(drive, DriveSpec):
        raise ValueError(f"drive = {drive!r} must be a DriveSpec (or None)")
    if drive is None or drive.ideal:
        return list(controller_blocks), []
    blocks, notes = list(controller_blocks), []
    read = {u for b in blocks for u in b.input_labels}
    extra = []
    if drive.sensors:
        rename = {s: f"{s}_meas" for s in _MEASURED if s in read}
        blocks = [_renamed(b, inputs=rename) for b in blocks]
        for angle, channel in (("theta_l", 0), ("theta_m", 1)):
            needs = [s for s in rename if _MEASURED[s][0] == angle]
            if not needs:
                continue
            extra.append(encoder(angle, drive.counts(angle),
                                 noise_std=drive.noise_std, seed=drive.seed,
                                 channel=channel, Ts=drive.Ts))
            speed = angle.replace("theta", "omega")
            if speed in rename:
                extra.append(speed_estimator(
                    f"{angle}_meas", drive.Ts, drive.speed_filter,
                    output=f"{speed}_meas"))
                notes.append(
                    f"{speed}: estimated from the {angle} encoder "
                    f"(backward difference, filter {drive.speed_filter:g} s)")
            if angle in rename:
                notes.append(f"{angle}: the encoder's reading")
    cmd = command
    if drive.has_actuator:
        cmd = f"{command}_cmd"
        blocks = [_renamed(b, inputs={command: cmd}, outputs={command: cmd})
                  for b in blocks]
    if drive.Ts is not None:
        out = []
        for b in blocks:
            d = drive.delay if cmd in b.output_labels else 0
            s = sample_block(b, drive.Ts, delay=d)
            notes.append(s.description)
            out.append(s)
        blocks = out
    if drive.has_actuator:
        extra.append(actuator(drive.T_max, drive.slew_rate,
                              drive.tau_torque, command=cmd,
                              output=command))
    return blocks + extra, notes


def torque_limit(T_max=math.inf, drive: DriveSpec | None = None):
    """The torque a controller limits its command to, and winds up
    against: the smaller of its own ``T_max`` and the drive's actuator
    limit.

    The one home of this rule: :func:`~twomass_ctrl.control.smc_loop.smc_loop`,
    :func:`~twomass_ctrl.control.pid.pid_loop`,
    :func:`~twomass_ctrl.control.rrc.rrc_loop` and
    :func:`~twomass_ctrl.control.statefb.statefb_loop` apply it to the drive
    they are given, so a controller never asks for more than the drive
    delivers and the PID's and the RRC's anti-windup see the limit that
    saturates them (``pid_loop(drive=DriveSpec(T_max=50))`` winds up
    against 50 N m).
    A ``T_max`` that is not a number is returned as it is, for the block's
    own check to name it.
    """
    if drive is None or not is_number(T_max):
        return T_max
    return min(T_max, drive.T_max)


def resolve_drive(Ts=None, delay=0, drive=None) -> DriveSpec | None:
    """``Ts``, ``delay`` and ``drive`` as one spec (``Ts``/``delay`` given
    override the spec's): what the loop factories' 0.2 keywords ``Ts=``
    and ``delay=`` mean (:mod:`twomass_ctrl.control.options`)."""
    if drive is not None and not isinstance(drive, DriveSpec):
        raise ValueError(f"drive = {drive!r} must be a twomass_ctrl."
                         "DriveSpec (or None)")
    if Ts is None and delay == 0:
        return drive
    base = drive or DriveSpec()
    return dataclasses.replace(
        base, Ts=base.Ts if Ts is None else Ts,
        delay=delay if delay != 0 else base.delay)


#: The drive of :func:`twomass_ctrl.studies.report.compare` and ``twomass-ctrl
#: report`` unless told otherwise: continuous time, exact sensors, the
#: torque limit :data:`DEFAULT_T_MAX`, the same for every controller.
REPORT_DRIVE = DriveSpec(T_max=DEFAULT_T_MAX)

#: A realistic drive, the measure of ``smc-discrete`` and the study's row
#: of honour:
#:
#: * ``Ts = 250 us`` (4 kHz): the position/speed loop rate of industrial
#:   servo drives, whose current loop runs at 8-16 kHz beneath it;
#: * ``delay = 1``: the command computed from the samples at ``t_k`` is
#:   applied at the next PWM update, ``t_{k+1}`` (one sample of
#:   computation delay, the usual single-rate implementation);
#: * ``encoder_counts = 2**17`` on both shafts: 17-bit encoders, the common
#:   resolution of servo motors' absolute encoders (a 4.8e-5 rad count,
#:   a quarter of the paper's 2e-4 rad band);
#: * ``T_max``: :data:`DEFAULT_T_MAX`, the report's 100 N m;
#: * the speed estimators' filter is the controller's to choose
#:   (``smc-discrete`` sets its own); the default 0.5 ms stays for the
#:   others.
REFERENCE_DRIVE = DriveSpec(Ts=2.5e-4, delay=1, encoder_counts=2 ** 17,
                            T_max=DEFAULT_T_MAX)
