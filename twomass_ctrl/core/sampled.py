"""Sample-and-hold blocks: discrete-time controllers in a continuous loop.

python-control cannot put a discrete-time block into a continuous
interconnect (``interconnect`` refuses mixed time bases) and
``input_output_response`` has no sample-and-hold. A :class:`SampledSystem`
is therefore a *continuous-time* ``NonlinearIOSystem`` whose states are the
discrete block's states and its held outputs, all with zero derivative: it
wires into an ordinary ``control.interconnect`` with the plant. The engines
(:func:`twomass_ctrl.run.simulate.simulate`) apply its discrete update at the sample
instants ``t_k = k Ts``:

1. its inputs ``u_k`` are read from the loop at ``t_k``;
2. ``y_k = g(t_k, x_k, u_k)`` and ``x_{k+1} = f(t_k, x_k, u_k)``;
3. the output becomes ``y_{k - delay}`` and is held (zero-order hold) until
   the next sample.

Blocks due at the same instant are evaluated in the loop's signal order
(one interrupt service routine: a block that reads another's output at
``t_k`` sees ``y_k``, unless that block has a delay); blocks of different
periods work if every period is a whole multiple of the shortest.

:func:`sampled` builds one from a discrete LTI system, from a continuous
LTI system (exact zero-order-hold discretisation) or from a toolbox block
(its own discrete update where it declares one, else explicit Euler).
Outside :func:`twomass_ctrl.run.simulate.simulate` (plain
``control.input_output_response``) the block only holds its initial output.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from .blocks import (
    BlockSystem,
    Kernel,
    check_params,
    is_number,
    jit,
    kernel_arguments,
    linearized_name,
    numeric_jacobian,
    point_vector,
    python_call,
)
from .lti import lti_kernel

__all__ = ["SampledSystem", "sampled", "check_period", "check_delay",
           "lowpass_step", "RULES"]

#: Discretisation rules: the kernel's ``update`` is the step map
#: ``x_{k+1}`` (``'discrete'``) or dx/dt, stepped by explicit Euler
#: ``x_{k+1} = x_k + Ts f(t_k, x_k, u_k)`` (``'euler'``).
RULES = ("discrete", "euler")


def check_period(Ts, name: str = "Ts") -> float:
    """``Ts`` as a float, or ``ValueError``: a finite number > 0 s."""
    try:
        # an int too large for a float (10**400) is not finite either
        ok = is_number(Ts) and math.isfinite(Ts) and Ts > 0
    except OverflowError:
        ok = False
    if not ok:
        raise ValueError(f"{name} = {Ts!r} must be a finite number > 0 "
                         "(seconds)")
    return float(Ts)


#: The longest computation delay, in samples, that :func:`check_delay`
#: accepts.
#:
#: A digital drive applies the command computed from the samples of
#: ``t_k`` at ``t_{k+1}`` (one sample), and with the PWM's update and a
#: fieldbus cycle within two or three samples; a loop whose dead time is
#: many samples long is sampled needlessly fast for it (a longer ``Ts``
#: models the same drive). 16 samples, several times any such delay, is
#: therefore certainly a mistake beyond it, typically a delay given in
#: other units (``delay=1000`` at ``Ts = 1e-3`` s is a whole second).
#:
#: The bound also keeps the cost in hand: the delay line is ``delay`` held
#: copies of the outputs (states ``<output>_buf<i>``), and the compiled
#: engine's generated ``sample_c`` shifts it with one statement per
#: slot, so the numba compilation of a loop grows faster than linearly in
#: the delay (measured on ``pid_loop``, Ts = 1 ms, 2 cores: 13 s at
#: ``delay=2``, 45 s at 50, 223 s at 200; ``delay=1000`` did not finish in
#: 14 minutes), while delays 0 to 16 all compiled in 11 to 18 s, once (the
#: compiled loop is cached on disk).
MAX_DELAY = 16


def check_delay(delay, name: str = "delay") -> int:
    """``delay`` as an int, or ``ValueError``: a whole number of samples in
    ``[0, MAX_DELAY]`` (:data:`MAX_DELAY`, 16)."""
    if isinstance(delay, (bool, np.bool_)) or not isinstance(
            delay, (int, np.integer)) or not 0 <= delay <= MAX_DELAY:
        raise ValueError(f"{name} = {delay!r} must be a whole number of "
                         f"samples in [0, {MAX_DELAY}] (a computation "
                         "delay longer than that is no drive's: see "
                         "twomass_ctrl.core.sampled.MAX_DELAY)")
    return int(delay)


@jit
def lowpass_step(v, rate, tau, Ts):
    """One exact (zero-order-hold) step of a first-order filter
    ``v' = (w - v)/tau`` from its current rate ``(w - v)/tau``:
    ``v + tau (1 - exp(-Ts/tau)) rate`` (stable and exact for any ``Ts``,
    where explicit Euler diverges beyond ``Ts = 2 tau``)."""
    return v + tau * (-math.expm1(-Ts / tau)) * rate


class SampledSystem(ct.NonlinearIOSystem):
    """A discrete-time block with sample-and-hold, for a continuous loop.

    Parameters
    ----------
    kernel : Kernel or None
        The discrete mathematics: ``output(t, x, u, y, *args)`` gives
        ``y_k``; ``update`` the step (see ``rule``); None for a static map.
        None for a plain python-control block (``python=`` then gives it;
        only the python engine can run such a block).
    Ts : float
        Sample period in s.
    rule : {'discrete', 'euler'}, optional
        Whether ``kernel.update`` is the step map ``x_{k+1}`` or dx/dt
        (explicit Euler).
    delay : int, optional
        Computation delay in whole samples, 0 to :data:`MAX_DELAY` (16):
        the output computed at ``t_k`` is applied from ``t_{k+delay}``.
        Before ``t_delay`` the delay line's initial contents are applied
        (zero unless ``x0`` sets the ``<output>_buf<i>`` states), so a run
        no longer than ``delay * Ts`` never sees the block's output.
    params, param_specs : dict
        Parameter values and ranges (as :class:`~twomass_ctrl.core.blocks.BlockSystem`).
    inputs, outputs, states : list of str
        The discrete block's signals and states.
    name : str, optional
        System name.
    python : tuple of callables, optional
        ``(update, output)`` with python-control's signature ``f(t, x, u,
        params)``, for a block without a kernel.
    rule_doc : str, optional
        How the block was discretised, for :attr:`description`.

    Notes
    -----
    Continuous states, in order: the discrete states, the held outputs
    (``<output>_held``), then ``delay`` older outputs per output
    (``<output>_buf<i>``). Initial held outputs are zero unless ``x0`` says
    otherwise; the first sample is at the start of the run.
    """

    # PLR0913: python-control's nlsys keywords, and the sample period, delay
    # and rule
    def __init__(self, kernel, Ts, *, rule="discrete", delay=0, params,  # noqa: PLR0913
                 param_specs, inputs, outputs, states=(), name=None,
                 python=None, rule_doc=""):
        self.Ts = check_period(Ts)
        self.delay = check_delay(delay)
        if rule not in RULES:
            raise ValueError(f"rule={rule!r}; choose one of "
                             f"{', '.join(RULES)}")
        if kernel is not None and not isinstance(kernel, Kernel):
            raise ValueError(f"kernel = {kernel!r} must be a "
                             "twomass_ctrl.core.blocks.Kernel or None")
        if kernel is None and python is None:
            raise ValueError("give a kernel, or python=(update, output)")
        if kernel is not None and states and kernel.update is None:
            raise ValueError(f"sampled block {name!r} has states "
                             f"{list(states)} but its kernel no update")
        self.kernel, self.rule, self.rule_doc = kernel, rule, rule_doc
        self.param_specs = dict(param_specs)
        # a plain python-control block's params have no declared ranges
        params = check_params(params, self.param_specs, where=name or "") \
            if kernel is not None else dict(params)
        self.n_discrete = len(states)
        self.n_held = len(outputs)
        self.discrete_states = list(states)
        self.discrete_outputs = list(outputs)
        labels = list(states) + [f"{y}_held" for y in outputs] + [
            f"{y}_buf{i}" for i in range(1, self.delay + 1) for y in outputs]
        nd, ny = self.n_discrete, self.n_held
        if kernel is not None:
            args_of = kernel_arguments(kernel)
            out_py = python_call(kernel.output, ny, args_of)
            upd_py = python_call(kernel.update, nd, args_of) if nd else None
        else:
            upd_py, out_py = python
        Tsv = self.Ts

        def step(t, xd, u, p):
            if nd == 0:
                return np.zeros(0)
            f = np.asarray(upd_py(t, xd, u, p), dtype=float).reshape(nd)
            return xd + Tsv * f if rule == "euler" else f
        self._py_output = out_py
        self._py_step = step

        def held_derivative(t, x, u, p):
            return np.zeros(len(labels))

        def held_output(t, x, u, p):
            return np.asarray(x[nd:nd + ny], dtype=float)
        super().__init__(held_derivative, held_output, params=params,
                         inputs=list(inputs), outputs=list(outputs),
                         states=labels, name=name)

    # ------------------------------------------------------------ sampling
    @property
    def direct_inputs(self) -> tuple:
        """Inputs that the applied output reads within one sample: none
        with a delay, else those of ``y_k`` (all for a block without a
        kernel)."""
        if self.delay:
            return ()
        if self.kernel is None:
            return tuple(range(self.ninputs))
        return self.kernel.direct_inputs(self.ninputs)

    def applied_output(self, t, x, u, params):
        """The output held after the sample at ``t``: ``y_k`` without a
        delay (``u`` must hold the direct inputs), else the output
        computed ``delay`` samples ago."""
        nd, ny, d = self.n_discrete, self.n_held, self.delay
        x = np.asarray(x, dtype=float)
        if d:
            return x[nd + ny + (d - 1) * ny:nd + ny + d * ny].copy()
        return np.asarray(self._py_output(t, x[:nd], u, params),
                          dtype=float).reshape(ny)

    def sample(self, t, x, u, params):
        """The block's states after the sample at ``t``, from its states
        ``x`` (all of them) and its inputs ``u`` at ``t``."""
        nd, ny, d = self.n_discrete, self.n_held, self.delay
        x = np.asarray(x, dtype=float)
        xd = x[:nd]
        y = np.asarray(self._py_output(t, xd, u, params),
                       dtype=float).reshape(ny)
        new = x.copy()
        new[:nd] = self._py_step(t, xd, u, params)
        if d == 0:
            new[nd:nd + ny] = y
        else:
            buf = x[nd + ny:].reshape(d, ny)
            new[nd:nd + ny] = buf[d - 1]
            new[nd + ny:] = np.vstack([y[None, :], buf[:d - 1]]).ravel()
        return new

    def linearize(self, x0=0.0, u0=None, t=0, params=None, eps=1e-6,
                  copy_names=True, name=None, **kwargs):
        """The block as a discrete-time linear system at ``dt = Ts``.

        State ``x_k``: all the block's states just before the sample at
        ``t_k``; ``x_{k+1}`` the states :meth:`sample` leaves, and ``y_k``
        the output held after it (:meth:`applied_output`), linearised by
        central differences at ``(x0, u0)`` (exact for a linear block up
        to rounding). A held output without delay is overwritten at each
        sample: a pole at zero that no input or output sees. Names are
        always kept (``copy_names`` is accepted for python-control's
        signature); python-control's continuous linearisation would read
        the held states as constants.
        """
        if kwargs:
            raise ValueError(f"linearize of the sampled block {self.name!r}"
                             f": {sorted(kwargs)} not supported (it keeps "
                             "the block's names)")
        n, m = self.nstates, self.ninputs
        x0 = point_vector(x0, n, "x0", self)
        u0 = point_vector(u0, m, "u0", self)
        p = {**self.params, **(params or {})}
        nd, ny = self.n_discrete, self.n_held

        def step(z):
            new = self.sample(t, z[:n], z[n:], p)
            return np.concatenate([new, new[nd:nd + ny]])
        J = numeric_jacobian(step, np.concatenate([x0, u0]), eps)
        A, B, C, D = J[:n, :n], J[:n, n:], J[n:, :n], J[n:, n:]
        return ct.ss(A, B, C, D, dt=self.Ts, inputs=self.input_labels,
                     outputs=self.output_labels, states=self.state_labels,
                     name=name or linearized_name(self))

    @property
    def description(self) -> str:
        """One line: period, delay and discretisation rule."""
        d = f", {self.delay}-sample delay" if self.delay else ""
        return (f"{self.name}: sampled at Ts = {self.Ts:g} s{d}; "
                f"{self.rule_doc or self.rule}")


# ------------------------------------------------------------- sampled()
def _lti_sampled(sys, Ts, delay, name):
    ss = ct.ss(sys) if isinstance(sys, ct.TransferFunction) else sys
    if ss.isdtime(strict=True):
        dt = ss.dt
        if dt is True or not math.isclose(float(dt), Ts, rel_tol=1e-9):
            raise ValueError(
                f"system {sys.name!r} is discrete with dt = {dt!r}, not the "
                f"sample period Ts = {Ts:g} s; build it with dt = Ts (or "
                "pass the continuous system: it is discretised exactly)")
        disc, doc = ss, "discrete-time LTI system as given"
    else:
        disc = ct.c2d(ss, Ts, method="zoh")
        doc = "exact zero-order-hold discretisation (c2d 'zoh')"
    kernel = lti_kernel(disc, discrete=True)
    return SampledSystem(kernel, Ts, rule="discrete", delay=delay, params={},
                         param_specs={}, inputs=ss.input_labels,
                         outputs=ss.output_labels, states=ss.state_labels
                         if ss.nstates else (), name=name or sys.name,
                         rule_doc=doc)


def sampled(system, Ts: float, delay: int = 0, name: str | None = None
            ) -> SampledSystem:
    """A block sampled at ``Ts`` with zero-order hold and a delay.

    Parameters
    ----------
    system : IO system
        One of

        * a discrete-time python-control LTI system with ``dt = Ts``
          (``ct.tf(..., dt=Ts)``, ``ct.c2d(...)``): used as it is;
        * a continuous-time LTI system (``ss``, ``tf``, a summing junction,
          a gain): discretised exactly for a zero-order-held input
          (``control.c2d(sys, Ts, 'zoh')``);
        * a :class:`~twomass_ctrl.core.blocks.BlockSystem`: its own discrete update
          where it declares one (the SMPE, the SMDs and the PID: explicit
          Euler for the sliding-mode injection, which for the SMD is
          Levant's discrete differentiator, and the exact step of their
          first-order filters, stable for any ``Ts``), a static block (the
          SMC laws, the feedforward) evaluated at the samples, else
          explicit Euler of its kernel;
        * any other ``NonlinearIOSystem``: explicit Euler of its update
          function (the python engine only: it has no kernel).
    Ts : float
        Sample period in s, > 0.
    delay : int, optional
        Computation delay in whole samples, 0 to :data:`MAX_DELAY` (16).
    name : str, optional
        Name of the sampled block (default: the block's).

    Returns
    -------
    SampledSystem

    Examples
    --------
    >>> import control as ct
    >>> import twomass_ctrl as tm
    >>> pi = ct.tf([2.0, 1.0], [1.0, 0.0], inputs="e", outputs="u", name="pi")
    >>> blk = tm.sampled(pi, 1e-3, delay=1)
    >>> blk.state_labels
    ['x[0]', 'u_held', 'u_buf1']
    """
    Ts = check_period(Ts)
    delay = check_delay(delay)
    if isinstance(system, SampledSystem):
        raise ValueError(f"block {system.name!r} is already sampled (Ts = "
                         f"{system.Ts:g} s)")
    if isinstance(system, ct.InterconnectedSystem):
        raise ValueError(f"{system.name!r} is an interconnect: sample its "
                         "blocks (tm.sampled on each) and interconnect those")
    if isinstance(system, (ct.StateSpace, ct.TransferFunction)):
        return _lti_sampled(system, Ts, delay, name)
    if not isinstance(system, ct.NonlinearIOSystem):
        raise ValueError(f"system = {system!r} is not a python-control IO "
                         "system")
    if not system.isctime():
        raise ValueError(f"{system.name!r} is a discrete-time nonlinear "
                         "system; give its step as a twomass_ctrl Kernel "
                         "(SampledSystem) instead")
    name = name or system.name
    if isinstance(system, BlockSystem):
        own = getattr(system, "discrete", None)
        if own is not None:
            kernel, doc = own(Ts)
            rule = "discrete"
        elif system.kernel.update is None:
            kernel, rule = system.kernel, "discrete"
            doc = "static map evaluated at the samples"
        else:
            kernel, rule = system.kernel, "euler"
            doc = "explicit Euler of the block's dynamics"
        return SampledSystem(kernel, Ts, rule=rule, delay=delay,
                             params=system.params,
                             param_specs=system.param_specs,
                             inputs=system.input_labels,
                             outputs=system.output_labels,
                             states=system.state_labels
                             if system.nstates else (),
                             name=name, rule_doc=doc)

    def upd(t, x, u, p):
        return system.updfcn(t, x, u, {**system.params, **p})

    def out(t, x, u, p):
        return system.outfcn(t, x, u, {**system.params, **p})
    return SampledSystem(None, Ts, rule="euler", delay=delay,
                         params=system.params, param_specs={},
                         inputs=system.input_labels,
                         outputs=system.output_labels,
                         states=system.state_labels if system.nstates else (),
                         name=name, python=(upd, out),
                         rule_doc="explicit Euler of the block's update "
                         "function (python engine only)")
