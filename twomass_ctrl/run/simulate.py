"""``simulate`` and ``simulate_batch``: a loop on a scenario, by name or
object, on either engine (:mod:`twomass_ctrl.core.engine` does the work)."""

from __future__ import annotations

import math
import warnings

import control as ct

from ..core.engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, run, run_batch
from ..core.engine.flat import precompile as _precompile
from ..core.engine.integrate import closed_loop
from .metrics import run_warnings
from .scenarios import Scenario, as_scenario

__all__ = ["simulate", "simulate_batch", "precompile", "RunWarning"]


def precompile(loops, scenarios=("ks22",), *, workers=None,
               progress=False) -> int:
    """Compile every loop closed on every scenario, in parallel processes.

    What :func:`simulate` compiles on the first run of each pair, done at
    once: pairs with the same code (``pid`` and ``pid-fast`` on one
    scenario; one scenario at several K_s) compile once, the distinct ones
    spread over ``workers`` processes (default: the CPUs available). The
    machine code goes to the disk cache, so later runs, here or in another
    process, load it. ``twomass-ctrl report``
    (:func:`~twomass_ctrl.studies.report.compare`)
    calls it before its runs; call it yourself before a notebook's.

    Parameters
    ----------
    loops : iterable of control.InputOutputSystem
        Open loops, as :func:`simulate` takes them.
    scenarios : iterable of Scenario or str, optional
        Each loop is closed on each (default: ``'ks22'``).
    workers, progress
        As :func:`twomass_ctrl.core.engine.flat.precompile` takes them, which
        compiles the closed loops (and returns the count).

    Returns
    -------
    int
        How many modules were compiled (0: everything was in the cache).
        Loops that only the python engine can run are skipped.
    """
    scenarios = [as_scenario(s) for s in scenarios]
    return _precompile((closed_loop(loop, s) for loop in loops
                        for s in scenarios), workers=workers,
                       progress=progress)


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def simulate(loop: ct.InputOutputSystem, scenario: Scenario | str, *,  # noqa: PLR0913
             engine: str = "auto", params: dict | None = None, x0=None,
             rtol: float = DEFAULT_RTOL, atol: float | dict = DEFAULT_ATOL,
             method: str = DEFAULT_METHOD, max_steps: int | None = None
             ) -> ct.TimeResponseData:
    """Simulate a loop on a scenario.

    Parameters
    ----------
    loop : control.InputOutputSystem
        A loop with inputs ``theta_ref``, ``theta_ref_dot``,
        ``theta_ref_ddot``, ``T_L`` (and optionally ``theta_ref_d3``,
        ``theta_ref_d4``), e.g. from :func:`~twomass_ctrl.control.smc_loop.smc_loop`.
    scenario : Scenario or str
        The run (sources, true parameters, grid, initial state), or the
        name of a built-in one.
    engine : {'auto', 'python', 'compiled'}, optional
        ``'python'``: ``control.input_output_response`` on the closed loop.
        ``'compiled'``: the flattened loop under CyRK's C++ integrator.
        ``'auto'`` (default): compiled when every block has a kernel, else
        python with a warning naming the block.
    params : dict, optional
        Parameter overrides on top of the scenario's (checked: an unknown
        key or a value out of range is a ``ValueError``).
    x0 : dict or array_like, optional
        Initial state (by state name, or a full 1-D vector); default the
        scenario's (at rest).
    rtol : float, optional
        Relative tolerance (see
        :data:`~twomass_ctrl.core.engine.integrate.DEFAULT_RTOL`).
    atol : float or dict, optional
        Absolute tolerance: one number for every state, or ``{state label:
        atol}`` for the states named (the others keep
        :data:`~twomass_ctrl.core.engine.integrate.DEFAULT_ATOL`), for states
        whose size is not the plant's; e.g. ``{"smd3_v": 1e-3}`` lets the
        tuned SMC run at rtol 1e-8 in its rtol 1e-6 step count
        (:func:`~twomass_ctrl.core.engine.integrate.atol_vector`).
    method : {'Radau', 'BDF', 'LSODA', 'RK45', 'RK23', 'DOP853'}, optional
        Integration method, the same algorithm on both engines (scipy's
        implementation, and on the compiled engine the engine's own Radau,
        or CyRK's implementation of another method).
    max_steps : int, optional
        Give up (``SimulationError``, "step limit reached") after this many
        solver steps in one segment, on either engine, e.g. to bound the
        cost of a candidate in a search. Default: no limit.

    Returns
    -------
    control.TimeResponseData
        Outputs and states on the scenario's grid, with named signals
        (``resp.outputs['theta_l']``). ``resp.warnings`` lists what makes a
        finished run a failure in all but name
        (:func:`twomass_ctrl.run.metrics.run_warnings`: the load lost, the
        torque at the drive's limit most of the time); each is also issued
        as a :class:`RunWarning`.

    Raises
    ------
    SimulationError
        If the solver fails or a state diverges; ``err.time`` is when.
    ValueError
        For a bad argument, naming it and its allowed range.

    Examples
    --------
    >>> import twomass_ctrl as tm
    >>> r = tm.simulate(tm.smc_loop(), tm.scenario("ks22", t_final=0.01))
    >>> r.outputs["theta_l"].shape
    (11,)
    """
    scenario = as_scenario(scenario)
    resp = _judged(loop, run(loop, scenario, engine=engine, params=params,
                             x0=x0, rtol=rtol, atol=atol, method=method,
                             max_steps=max_steps))
    for text in resp.warnings:
        warnings.warn(f"{loop.name} on {scenario.name}: {text}", RunWarning,
                      stacklevel=2)
    return resp


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def simulate_batch(loop: ct.InputOutputSystem, scenario: Scenario | str,  # noqa: PLR0913
                   params_list, *, workers: int | None = None,
                   rtol: float = DEFAULT_RTOL, atol: float | dict = DEFAULT_ATOL,
                   method: str = DEFAULT_METHOD, errors: str = "raise",
                   max_steps: int | None = None) -> list:
    """Simulate one loop over many parameter sets on the compiled engine.

    Parameters
    ----------
    loop, scenario
        As in :func:`simulate`.
    params_list : sequence of dict
        One parameter override dict per run (e.g. ``[{'K_s': k} for k in
        ...]``), all checked before any run starts.
    workers : int, optional
        Threads (default: the machine's cores). CyRK's solver releases the
        GIL, so the runs proceed in parallel; the kernels are compiled once.
    errors : {'raise', 'return'}, optional
        On a bad parameter set or a failed run, raise (naming the index
        ``params_list[i]``), or put the exception (``ValueError`` or
        :class:`~twomass_ctrl.core.engine.integrate.SimulationError`) in its
        place in the result.
    max_steps : int, optional
        Step limit per segment (see :func:`simulate`).

    Returns
    -------
    list of control.TimeResponseData (or exceptions)
        One per parameter set, in input order; each response has
        ``warnings`` as in :func:`simulate` (not issued as warnings: a
        batch is read by its caller).
    """
    return [r if isinstance(r, Exception) else _judged(loop, r)
            for r in run_batch(loop, as_scenario(scenario), params_list,
                               workers=workers, rtol=rtol, atol=atol,
                               method=method, errors=errors,
                               max_steps=max_steps)]


class RunWarning(UserWarning):
    """A run finished but failed in all but name (the load lost, the torque
    at its limit most of the time): :func:`simulate` says so."""


def _judged(loop, resp):
    """``resp`` with ``resp.warnings``: :func:`~twomass_ctrl.run.metrics.
    run_warnings` at the loop's drive's torque limit (none known: only the
    load is judged)."""
    T_max = getattr(getattr(loop, "drive", None), "T_max", math.inf)
    resp.warnings = run_warnings(resp, T_max)
    return resp
