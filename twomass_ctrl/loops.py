"""Closed loops wired with ``control.interconnect``.

A loop built here has the reference signals and the load torque as external
inputs, so it can be driven by any signals through
``control.input_output_response``. :func:`close_loop` attaches source blocks
(a scenario's reference and load torque) to those inputs and returns a
single-level interconnect, so python-control evaluates the sources exactly
at every solver time instead of interpolating sampled inputs.
"""

from __future__ import annotations

import control as ct
import numpy as np

from ._blocks import check_params
from .estimators import ESTIMATOR_GAINS, ESTIMATOR_SPECS, smd, smpe
from .plant import NOMINAL_PARAMS, NOMINAL_SPECS, perturbation_block, plant
from .smc import SMC_GAINS, SMC_SPECS, lower_smc, upper_smc

__all__ = ["GAIN_PRESETS", "SMC_OUTPUTS", "LOOP_INPUTS", "smc_gains",
           "smc_loop", "close_loop", "leaf_systems", "param_specs"]

#: Named gain sets of the SMC loop.
#:
#: ``'paper'``: Table 3 with Section V's ``k_m = 450|x1| + 450|x3|``.
#:
#: ``'tuned'``: found by the worst-case search of :mod:`twomass_ctrl.tuning`
#: with a 100 N m motor torque limit, reproduced by
#: ``twomass-ctrl tune --budget 150 --seed 2 --T-max 100`` (seeds 1 and 3
#: stall at 0.310 s and ~0.31 s). Worst settling time of |e_l| <= 2e-4 rad
#: over K_s = 21, 24, ..., 39 on the paper's sine and load torque: 0.267 s
#: (2 s horizon; the same on 5 s). It keeps the limit: an SMC tuned this
#: hard without one needs kN m at start-up. Tuned for the sine: on the
#: ideal-step staircase (``piecewise``) it saturates into a +-100 N m limit
#: cycle; on ``piecewise-smooth`` it tracks to 4e-6 rad.
GAIN_PRESETS = {
    "paper": {**SMC_GAINS, **ESTIMATOR_GAINS},
    "tuned": {
        "k_l": 57.005686569369715,
        "lambda_l": 49.32745009096111,
        "lambda_m": 116.46405840135154,
        "q_m": 10.84443878729421,
        "k_m0": 0.0,
        "k_m1": 3246.8743655402777,
        "k_m3": 3246.8743655402777,
        "T_max": 100.0,
        "k_o1": 116.90763053090151,
        "gamma_1": 13.65417107746785,
        "tau_1": 4.330785275734035e-05,
        "k_o2": 154.56867511216626,
        "gamma_2": 26.97680224137605,
        "tau_2": 6.206841014240396e-05,
        "k_o3": 154.56867511216626,
        "gamma_3": 26.97680224137605,
        "tau_3": 6.206841014240396e-05,
    },
}

#: External inputs of every loop built here.
LOOP_INPUTS = ["theta_ref", "theta_ref_dot", "theta_ref_ddot", "T_L"]

#: Outputs of :func:`smc_loop`: every signal the paper plots, and more.
SMC_OUTPUTS = ["theta_l", "omega_l", "theta_m", "omega_m", "T_sp",
               "theta_ref", "T_L", "u_l", "T_m", "s_l", "s_m", "e_l",
               "e_l_dot", "e_m", "delta_l", "delta_l_hat", "u_l_dot_hat",
               "u_l_ddot_hat"]


def smc_gains(gains="paper"):
    """Resolve a gain preset name or dict into a full, checked gain dict.

    Parameters
    ----------
    gains : str or dict, optional
        A key of :data:`GAIN_PRESETS`, or a dict of overrides of the paper
        preset (a dict may itself hold ``'preset'``: the base preset name).

    Returns
    -------
    dict
        Every SMC and estimator gain.
    """
    if isinstance(gains, str):
        if gains not in GAIN_PRESETS:
            raise ValueError(f"unknown gain preset {gains!r}; known presets: "
                             f"{', '.join(GAIN_PRESETS)}")
        return dict(GAIN_PRESETS[gains])
    gains = dict(gains)
    out = smc_gains(gains.pop("preset", "paper"))
    out.update(check_params(gains, {**SMC_SPECS, **ESTIMATOR_SPECS},
                            where="SMC gains"))
    return out


def _pick(values, keys):
    return {k: values[k] for k in keys if k in values}


def smc_loop(gains="paper", *, nominal=None, smoothing="atan", plant_block=None,
             upper=None, lower=None, estimator=None, differentiators=None,
             perturbation=None, name="smc_loop"):
    """The paper's back-stepping SMC loop around the two-mass plant.

    Parameters
    ----------
    gains : str or dict, optional
        Gain preset name or overrides (see :func:`smc_gains`).
    nominal : dict, optional
        The controller's nominal model, ``*_n`` keys (default Table 2).
    smoothing : {'atan', 'tanh', 'sat', 'sign'}, optional
        Replacement of sgn(s_m) in the lower block.
    plant_block, upper, lower, estimator, perturbation : IO system, optional
        Replacements of the plant, the upper and lower SMC, the SMPE and the
        true-perturbation probe. A replacement must use the same signal names
        (see :data:`SMC_OUTPUTS`); anything python-control can interconnect
        works, e.g. a block that outputs a constant ``delta_l_hat = 0``.
    differentiators : list of IO systems, optional
        Replacement of the two SMDs: systems that together produce
        ``u_l_dot_hat`` and ``u_l_ddot_hat`` from ``u_l``.
    name : str, optional
        System name.

    Returns
    -------
    control.InterconnectedSystem
        Inputs :data:`LOOP_INPUTS`, outputs :data:`SMC_OUTPUTS`; its params
        hold the true plant (``K_s`` ...), the nominal model (``K_s_n`` ...)
        and every gain, each under its own key.

    Notes
    -----
    ::

        theta_ref,'.''  +----------+ u_l  +----------+ T_m  +-------+
        --------------->| upper SMC|----->| lower SMC|----->| plant |--+-> theta_l
                        +----------+  |   +----------+      +-------+  |
                  delta_l_hat ^       +-> SMD2 -> SMD3 --^ u_l', u_l''  |
                              +-- SMPE <------ theta_l, omega_l, theta_m

    Examples
    --------
    >>> import twomass_ctrl as tm
    >>> loop = tm.smc_loop()
    >>> loop.input_labels
    ['theta_ref', 'theta_ref_dot', 'theta_ref_ddot', 'T_L']
    """
    g = smc_gains(gains)
    nom = dict(NOMINAL_PARAMS)
    if nominal:
            nom.update(check_params(nominal, NOMINAL_SPECS, where="nominal model"))
    blocks = [
        plant_block if plant_block is not None else plant(),
        upper if upper is not None else upper_smc(
            {**nom, **_pick(g, ("k_l", "lambda_l"))}),
        lower if lower is not None else lower_smc(
            {**nom, **_pick(g, ("lambda_m", "q_m", "k_m0", "k_m1", "k_m3",
                                "T_max"))},
            smoothing=smoothing),
        estimator if estimator is not None else smpe(
            {**nom, **_pick(g, ("k_o1", "gamma_1", "tau_1"))}),
    ]
    if differentiators is None:
        differentiators = [
            smd(2, "u_l", "u_l_dot_hat", _pick(g, ("k_o2", "gamma_2", "tau_2"))),
            smd(3, "u_l_dot_hat", "u_l_ddot_hat",
                _pick(g, ("k_o3", "gamma_3", "tau_3")))]
    blocks += list(differentiators)
    blocks.append(perturbation if perturbation is not None
                  else perturbation_block(_pick(nom, ("K_s_n", "J_l_n", "B_l_n"))))
    return ct.interconnect(blocks, inplist=LOOP_INPUTS, inputs=LOOP_INPUTS,
                           outlist=_outlist(blocks, SMC_OUTPUTS),
                           outputs=SMC_OUTPUTS, name=name)


def _outlist(blocks, names):
    """Output specs by name: a block output, else a block input (a loop
    input such as ``theta_ref`` is reported as the signal a block receives)."""
    specs = []
    for label in names:
        if any(label in b.output_labels for b in blocks):
            specs.append(label)
            continue
        owner = next((b for b in blocks if label in b.input_labels), None)
        if owner is None:
            raise ValueError(f"no block of the loop has a signal {label!r}")
        specs.append(f"{owner.name}.{label}")
    return specs


def _signal(sys, kind, index):
    labels = sys.input_labels if kind == "input" else sys.output_labels
    return f"{sys.name}.{labels[index]}"


def _locate(offsets, sizes, index):
    """Subsystem number and local index of a global signal index."""
    for k, (off, n) in enumerate(zip(offsets, sizes)):
        if off <= index < off + n:
            return k, index - off
    raise IndexError(index)


def close_loop(loop, *sources, name=None):
    """Attach source blocks to a loop's external inputs, in one level.

    Parameters
    ----------
    loop : control.InputOutputSystem
        The loop; an ``InterconnectedSystem`` is rebuilt flat from its
        subsystems and connection maps (no nesting, so python-control does
        not re-solve an inner interconnect on every call), anything else is
        wrapped.
    *sources : IO systems without inputs
        Each output feeds the loop input of the same name.
    name : str, optional
        Name of the result (default: the loop's).

    Returns
    -------
    control.InterconnectedSystem
        The loop's outputs and states, with the inputs no source covers left
        as external inputs, and the sources' params merged in.
    """
    name = name or loop.name
    params = {k: v for src in sources for k, v in src.params.items()}
    params.update(loop.params)
    provided = {}
    for src in sources:
        if src.ninputs:
            raise ValueError(f"source {src.name!r} has inputs; a source "
                             "block must have none")
        for j, label in enumerate(src.output_labels):
            provided[label] = (src, j)
    ext_inputs = [u for u in loop.input_labels if u not in provided]
    if len(ext_inputs) == loop.ninputs:
        return loop         # nothing to attach (e.g. an already closed loop)

    if not isinstance(loop, ct.InterconnectedSystem):
        connections = [[f"{loop.name}.{u}", f"{provided[u][0].name}.{u}"]
                       for u in loop.input_labels if u in provided]
        ignored = [f"{src.name}.{label}" for label, (src, _) in
                   provided.items() if label not in loop.input_labels]
        return ct.interconnect(
            [loop, *sources], connections=connections, ignore_outputs=ignored,
            inplist=[f"{loop.name}.{u}" for u in ext_inputs],
            inputs=ext_inputs,
            outlist=[f"{loop.name}.{y}" for y in loop.output_labels],
            outputs=loop.output_labels, name=name, params=params)

    subs = loop.syslist
    in_sizes = [s.ninputs for s in subs]
    out_sizes = [s.noutputs for s in subs]
    n_sub_out = sum(out_sizes)

    def sub_input(i):
        k, j = _locate(loop.input_offset, in_sizes, i)
        return subs[k], j

    connections = []
    for i, j in zip(*np.nonzero(loop.connect_map)):
        s_in, li = sub_input(i)
        k, lj = _locate(loop.output_offset, out_sizes, j)
        connections.append([_signal(s_in, "input", li),
                            (subs[k].name, subs[k].output_labels[lj],
                             loop.connect_map[i, j])])
    inplist = [[] for _ in ext_inputs]
    for i, e in zip(*np.nonzero(loop.input_map)):
        s_in, li = sub_input(i)
        label = loop.input_labels[e]
        if label in provided:
            src, sj = provided[label]
            connections.append([_signal(s_in, "input", li),
                                (src.name, src.output_labels[sj],
                                 loop.input_map[i, e])])
        else:
            inplist[ext_inputs.index(label)].append(_signal(s_in, "input", li))

    outlist = []
    for row in loop.output_map:
        terms = []
        for j in np.nonzero(row)[0]:
            if j < n_sub_out:
                k, lj = _locate(loop.output_offset, out_sizes, j)
                terms.append((subs[k].name, subs[k].output_labels[lj], row[j]))
            else:
                s_in, li = sub_input(j - n_sub_out)
                terms.append((s_in.name, s_in.input_labels[li], row[j]))
        outlist.append(terms)
    # the loop's own unused signals were the loop author's choice: no warning
    return ct.interconnect(
        [*subs, *sources], connections=connections, inplist=inplist,
        check_unused=False,
        inputs=ext_inputs, outlist=outlist, outputs=loop.output_labels,
        states=loop.state_labels, name=name, params=params)


def leaf_systems(sys):
    """All non-interconnect subsystems of ``sys``, depth first, in order."""
    if isinstance(sys, ct.InterconnectedSystem):
        return [leaf for sub in sys.syslist for leaf in leaf_systems(sub)]
    return [sys]


def param_specs(sys):
    """Allowed ranges of every parameter a system's kernel blocks read."""
    specs = {}
    for leaf in leaf_systems(sys):
        specs.update(getattr(leaf, "param_specs", {}))
    return specs
