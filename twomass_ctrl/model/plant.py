"""Two-mass drive: motor, flexible shaft, load.

::

        T_m                 K_s                  T_L
     --->[ J_m ]~~~~~~~~/\\/\\/\\/\\~~~~~~~~[ J_l ]<---
          B_m  theta_m    T_sp        theta_l  B_l

The true plant's parameters use the plain keys of :data:`PLANT_PARAMS`
(``K_s``, ``J_m``, ``J_l``, ``B_m``, ``B_l``). The controller's nominal model
uses the same names with the suffix ``_n`` (:data:`NOMINAL_PARAMS`), so that
inside an ``interconnect`` a run with ``params={'K_s': 22.0}`` changes the
shaft of the plant and nothing in the controller.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import control as ct
import numpy as np

from ..core.blocks import (
    BlockSystem,
    Kernel,
    check_params,
    jit,
    nonnegative,
    positive,
)
from ..paper import TABLE2

__all__ = [
    "PLANT_PARAMS", "NOMINAL_PARAMS", "PLANT_SPECS", "NOMINAL_SPECS",
    "STATES", "NONLINEAR_PARAMS", "NONLINEAR_SPECS", "mass_accelerations",
    "two_mass_accelerations", "shaft_torque", "backlash_twist",
    "friction_torque", "model_coefficients",
    "load_perturbation", "nominal_coefficients", "motor_perturbation",
    "flatness_matrix", "plant", "linear_plant", "perturbation_block",
    "resonance_frequencies",
]

#: Table 2 of the paper, SI units (N m/rad, kg m^2, N m s/rad).
PLANT_PARAMS = dict(TABLE2)

#: The controller's nominal model: Table 2 again, under ``*_n`` keys.
NOMINAL_PARAMS = {k + "_n": v for k, v in PLANT_PARAMS.items()}

PLANT_SPECS = {
    "K_s": positive("N m/rad", "shaft stiffness K_s"),
    "J_m": positive("kg m^2", "motor inertia J_m"),
    "J_l": positive("kg m^2", "load inertia J_l"),
    "B_m": nonnegative("N m s/rad", "motor viscous friction B_m"),
    "B_l": nonnegative("N m s/rad", "load viscous friction B_l"),
}
NOMINAL_SPECS = {
    k + "_n": spec._replace(doc="nominal " + spec.doc)
    for k, spec in PLANT_SPECS.items()
}

STATES = ["theta_l", "omega_l", "theta_m", "omega_m"]


@jit
def mass_accelerations(T_sp, F_l, F_m, T_m, T_L, J_m, J_l):
    """Load and motor angular accelerations, Eq. (1)-(2), general form.

    ``J_l theta_l'' = T_sp - F_l - T_L`` and ``J_m theta_m'' = T_m - T_sp -
    F_m``, with ``T_sp`` the shaft torque and ``F_l``, ``F_m`` the friction
    torques of load and motor. With ``T_sp = K_s (theta_m - theta_l)`` and
    viscous friction ``F = B omega`` this is the paper's Eq. (1)-(2).
    Returns ``(omega_l', omega_m')``.
    """
    return ((T_sp - F_l - T_L) / J_l,                # Eq. (2)
            (T_m - T_sp - F_m) / J_m)                # Eq. (1)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def two_mass_accelerations(theta_l, omega_l, theta_m, omega_m, T_m, T_L,  # noqa: PLR0913
                           K_s, J_m, J_l, B_m, B_l):
    """Load and motor angular accelerations of Eq. (1)-(2) (linear shaft,
    viscous friction only).

    ``J_m theta_m'' = T_m - K_s (theta_m - theta_l) - B_m theta_m'`` and
    ``J_l theta_l'' = K_s (theta_m - theta_l) - B_l theta_l' - T_L``.
    Returns ``(omega_l', omega_m')``.
    """
    return mass_accelerations(K_s * (theta_m - theta_l), B_l * omega_l,
                              B_m * omega_m, T_m, T_L, J_m, J_l)


@jit
def shaft_torque(theta_l, theta_m, K_s):
    """Torsional torque of the shaft, ``T_sp = K_s (theta_m - theta_l)``."""
    return K_s * (theta_m - theta_l)


@jit
def backlash_twist(twist, b):
    """Effective twist of a shaft with backlash (a dead zone, Nordin and
    Gutman's model): 0 for ``|twist| <= b``, else ``twist -+ b``; the shaft
    torque is ``K_s`` times it. ``b = 0`` gives the twist itself."""
    if twist > b:
        return twist - b
    if twist < -b:
        return twist + b
    return 0.0


@jit
def friction_torque(omega, B, F_c, F_s, w_s, w_eps):
    """Viscous, Coulomb and Stribeck friction torque of one mass.

    ``F = B omega + (F_c + (F_s - F_c) exp(-(omega/w_s)^2))
    tanh(omega/w_eps)``: the Coulomb level ``F_c``, a breakaway level
    ``F_s`` near rest that decays over the Stribeck speed ``w_s``, and
    viscous friction ``B``. The sign function of stick-slip is regularised
    by ``tanh(omega/w_eps)``: smooth, so a stiff solver (Radau) integrates
    it, and a torque ``T`` below breakaway lets the mass creep at about
    ``w_eps atanh(T/F_c)`` instead of holding it exactly (choose ``w_eps``
    small against the speeds of interest; its slope ``F_s/w_eps`` sets the
    stiffness).
    """
    level = F_c + (F_s - F_c) * math.exp(-(omega / w_s) ** 2)
    return B * omega + level * math.tanh(omega / w_eps)


@jit
def model_coefficients(K_s, J_m, J_l, B_m, B_l):
    """Signed coefficients of Eq. (5) and Eq. (9).

    Returns ``(a1, a2, b1, c1, c2, c3, b2)`` with ``a1 = -K_s/J_l``,
    ``a2 = -B_l/J_l``, ``b1 = K_s/J_l``, ``c1 = K_s/J_m``, ``c2 = -K_s/J_m``,
    ``c3 = -B_m/J_m``, ``b2 = 1/J_m`` (signs per the reading notes,
    ``docs/paper-notes.md``: Table 4 lists magnitudes only).
    """
    return (-K_s / J_l, -B_l / J_l, K_s / J_l,
            K_s / J_m, -K_s / J_m, -B_m / J_m, 1.0 / J_m)


@jit
def load_perturbation(theta_l, omega_l, theta_m, T_L, d_a1, d_a2, d_b1, J_l):
    """True lumped perturbation of the upper subsystem, Eq. (6)-(7).

    ``delta_l = omega_l' - (a1n x1 + a2n x2 + b1n x3)``, which with only
    K_s uncertain is Eq. (7): ``Delta a1 x1 + Delta b1 x3 + d(t)`` with
    ``d = -T_L/J_l``. ``d_a1, d_a2, d_b1`` are the differences of the true
    and nominal coefficients of Eq. (5) (:func:`model_coefficients`), so it
    stays exact if J_l or B_l are perturbed too.
    """
    return d_a1 * theta_l + d_a2 * omega_l + d_b1 * theta_m - T_L / J_l


def nominal_coefficients(p: Mapping) -> dict:
    """Eq. (5) and (9)'s nominal coefficients from a params dict, by name.

    Parameter-only arithmetic, done once per run by the blocks' ``derive``
    step instead of at every evaluation.
    """
    names = ("a1n", "a2n", "b1n", "c1n", "c2n", "c3n", "b2n")
    return dict(zip(names, model_coefficients(
        *(float(p[k]) for k in NOMINAL_PARAMS))))


def motor_perturbation(theta_l, theta_m, omega_m, T_m, true, nominal):
    """True lumped perturbation of the lower subsystem, Eq. (10)-(11).

    ``delta_m = omega_m' - (c1n x1 + c2n x3 + c3n x4 + b2n u)``; with only
    K_s uncertain this is Eq. (11), ``Delta c1 x1 + Delta c2 x3``.

    Parameters
    ----------
    theta_l, theta_m, omega_m, T_m : float or ndarray
        States and torque (arrays: a whole response).
    true, nominal : dict
        True plant (``K_s`` ...) and nominal model (``K_s`` ... or
        ``K_s_n`` ...) parameters.
    """
    def coeffs(p, suffix):
        return model_coefficients(*(p[k + suffix] for k in PLANT_PARAMS))
    nominal = {k + "_n": v for k, v in nominal.items()} if "K_s" in nominal \
        else nominal
    _, _, _, c1, c2, c3, b2 = coeffs(true, "")
    _, _, _, c1n, c2n, c3n, b2n = coeffs(nominal, "_n")
    return (c1 - c1n) * theta_l + (c2 - c2n) * theta_m \
        + (c3 - c3n) * omega_m + (b2 - b2n) * T_m


def flatness_matrix(K_s: float, J_m: float, J_l: float, B_m: float,
                    B_l: float) -> np.ndarray:
    """Nominal motor-side signals from the load trajectory (T_L = 0).

    The plant is flat in ``theta_l``: inverting Eq. (2) and then Eq. (1),
    with ``th_k`` the k-th derivative of ``theta_l``::

        T_sp    = J_l th_2 + B_l th_1
        theta_m = th_0 + T_sp / K_s
        omega_m = th_1 + (J_l th_3 + B_l th_2) / K_s
        T_m     = J_m omega_m' + B_m omega_m + T_sp

    Returns
    -------
    ndarray, shape (4, 5)
        Rows ``theta_m, omega_m, T_sp, T_m``; columns ``th_0 .. th_4``.
    """
    T_sp = np.array([0.0, B_l, J_l, 0.0, 0.0])
    theta_m = np.array([1.0, 0, 0, 0, 0]) + T_sp / K_s
    omega_m = np.array([0.0, 1.0, 0, 0, 0]) + np.roll(T_sp, 1) / K_s
    omega_m_dot = np.roll(omega_m, 1)
    T_m = J_m * omega_m_dot + B_m * omega_m + T_sp
    return np.vstack([theta_m, omega_m, T_sp, T_m])


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _plant_update(t, x, u, dx, K_s, J_m, J_l, B_m, B_l):  # noqa: PLR0913
    dx[0] = x[1]
    dx[2] = x[3]
    dx[1], dx[3] = two_mass_accelerations(x[0], x[1], x[2], x[3], u[0], u[1],
                                          K_s, J_m, J_l, B_m, B_l)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _plant_output(t, x, u, y, K_s, J_m, J_l, B_m, B_l):  # noqa: PLR0913
    # element by element: an array-to-array copy checks for overlap and
    # cost 20x this kernel's arithmetic
    for i in range(4):
        y[i] = x[i]
    y[4] = shaft_torque(x[0], x[2], K_s)


@jit
def _perturbation_output(t, x, u, y, d_a1, d_a2, d_b1, J_l):
    y[0] = load_perturbation(u[0], u[1], u[2], u[3], d_a1, d_a2, d_b1, J_l)


def _perturbation_arguments(p):
    # parameter-only arithmetic, once per run: Eq. (5)'s coefficients of the
    # true plant minus the nominal model's
    a1, a2, b1, *_ = model_coefficients(*(p[k] for k in PLANT_PARAMS))
    a1n, a2n, b1n, *_ = model_coefficients(
        *(p[k + "_n"] for k in PLANT_PARAMS))
    return {"d_a1": a1 - a1n, "d_a2": a2 - a2n, "d_b1": b1 - b1n,
            "J_l": p["J_l"]}


_PLANT_KERNEL = Kernel(output=_plant_output, update=_plant_update,
                       param_names=tuple(PLANT_PARAMS), feedthrough=False,
                       linear=True)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _drive_update(t, x, u, dx, K_s, J_m, J_l, B_m, B_l, F_c_m, F_s_m, w_s_m,  # noqa: PLR0913
                  F_c_l, F_s_l, w_s_l, w_eps, b_bl):
    T_sp = K_s * backlash_twist(x[2] - x[0], b_bl)
    dx[0] = x[1]
    dx[2] = x[3]
    dx[1], dx[3] = mass_accelerations(
        T_sp, friction_torque(x[1], B_l, F_c_l, F_s_l, w_s_l, w_eps),
        friction_torque(x[3], B_m, F_c_m, F_s_m, w_s_m, w_eps), u[0], u[1],
        J_m, J_l)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _drive_output(t, x, u, y, K_s, J_m, J_l, B_m, B_l, F_c_m, F_s_m, w_s_m,  # noqa: PLR0913
                  F_c_l, F_s_l, w_s_l, w_eps, b_bl):
    for i in range(4):
        y[i] = x[i]
    y[4] = K_s * backlash_twist(x[2] - x[0], b_bl)


#: Friction and backlash of :func:`plant` (``friction=``, ``backlash=``):
#: Coulomb level, breakaway level and Stribeck speed of motor (``_m``) and
#: load (``_l``), the regularisation speed, the backlash half-width.
NONLINEAR_PARAMS = {"F_c_m": 0.0, "F_s_m": 0.0, "w_s_m": 0.1,
                    "F_c_l": 0.0, "F_s_l": 0.0, "w_s_l": 0.1,
                    "w_eps": 1e-3, "b_bl": 0.0}
NONLINEAR_SPECS = {
    "F_c_m": nonnegative("N m", "motor Coulomb friction F_c_m"),
    "F_s_m": nonnegative("N m", "motor breakaway friction F_s_m"),
    "w_s_m": positive("rad/s", "motor Stribeck speed w_s_m"),
    "F_c_l": nonnegative("N m", "load Coulomb friction F_c_l"),
    "F_s_l": nonnegative("N m", "load breakaway friction F_s_l"),
    "w_s_l": positive("rad/s", "load Stribeck speed w_s_l"),
    "w_eps": positive("rad/s", "friction regularisation speed w_eps"),
    "b_bl": nonnegative("rad", "shaft backlash half-width b_bl"),
}
_DRIVE_KERNEL = Kernel(output=_drive_output, update=_drive_update,
                       param_names=(*PLANT_PARAMS, *NONLINEAR_PARAMS),
                       feedthrough=False)


def plant(params: Mapping | None = None, name: str = "plant", *,
          friction: Mapping | None = None,
          backlash: float | None = None) -> BlockSystem:
    """Nonlinear two-mass plant of Eq. (1)-(3).

    Parameters
    ----------
    params : dict, optional
        Overrides of :data:`PLANT_PARAMS` (true plant: ``K_s``, ``J_m``,
        ``J_l``, ``B_m``, ``B_l``).
    name : str, optional
        System name.
    friction : dict, optional
        Coulomb and Stribeck friction on top of the viscous ``B_m``,
        ``B_l`` (:func:`friction_torque`): any of ``F_c_m``, ``F_s_m``
        (N m), ``w_s_m`` (rad/s) for the motor, the same with ``_l`` for
        the load, and ``w_eps`` (rad/s, regularisation); see
        :data:`NONLINEAR_PARAMS` for the defaults. ``F_s`` defaults to
        ``F_c`` (no breakaway peak).
    backlash : float, optional
        Half-width ``b_bl`` (rad) of a dead zone in the shaft's twist
        (:func:`backlash_twist`).

    Returns
    -------
    BlockSystem
        Inputs ``T_m`` (motor torque, N m) and ``T_L`` (load torque, N m);
        states ``theta_l``, ``omega_l``, ``theta_m``, ``omega_m`` (rad,
        rad/s); outputs the four states and the shaft torque ``T_sp``.
        With ``friction`` or ``backlash`` the block also has the
        :data:`NONLINEAR_PARAMS` keys (so a sweep can vary them); without
        them it is exactly the paper's linear plant.

    Notes
    -----
    With ``x = [theta_l, omega_l, theta_m, omega_m]`` (Eq. 3)::

        x1' = x2
        x2' = (K_s (x3 - x1) - B_l x2 - T_L) / J_l
        x3' = x4
        x4' = (T_m - K_s (x3 - x1) - B_m x4) / J_m
        T_sp = K_s (x3 - x1)

    and with friction and backlash (:func:`mass_accelerations`)::

        T_sp = K_s dz_b(x3 - x1)
        x2' = (T_sp - F_l(x2) - T_L) / J_l
        x4' = (T_m - T_sp - F_m(x4)) / J_m

    Examples
    --------
    >>> import twomass_ctrl as tm
    >>> sys = tm.plant()
    >>> sys.output_labels
    ['theta_l', 'omega_l', 'theta_m', 'omega_m', 'T_sp']
    >>> sorted(tm.plant(backlash=0.01).params)[:3]
    ['B_l', 'B_m', 'F_c_l']
    """
    if friction is None and backlash is None:
        values = dict(PLANT_PARAMS)
        values.update(check_params(params or {}, PLANT_SPECS, where=name))
        return BlockSystem(_PLANT_KERNEL, params=values,
                           param_specs=PLANT_SPECS, inputs=["T_m", "T_L"],
                           outputs=STATES + ["T_sp"], states=STATES,
                           name=name)
    if friction is not None and not isinstance(friction, Mapping):
        keys = ", ".join(k for k in NONLINEAR_PARAMS if k != "b_bl")
        raise ValueError(f"friction = {friction!r} must be a dict of {keys}")
    friction = dict(friction or {})
    if "b_bl" in friction:
        raise ValueError("give the backlash as backlash=, not in friction")
    for side in ("m", "l"):
        if f"F_c_{side}" in friction and f"F_s_{side}" not in friction:
            friction[f"F_s_{side}"] = friction[f"F_c_{side}"]
    extra = {**friction, **({} if backlash is None else {"b_bl": backlash})}
    specs = {**PLANT_SPECS, **NONLINEAR_SPECS}
    values = {**PLANT_PARAMS, **NONLINEAR_PARAMS}
    values.update(check_params({**extra, **(params or {})}, specs,
                               where=name))
    return BlockSystem(_DRIVE_KERNEL, params=values, param_specs=specs,
                       inputs=["T_m", "T_L"], outputs=STATES + ["T_sp"],
                       states=STATES, name=name)


def perturbation_block(params: Mapping | None = None,
                       name: str = "perturbation") -> BlockSystem:
    """Static block giving the true ``delta_l`` of Eq. (7), for comparison.

    It reads the true plant's keys (``K_s`` ..., the same values the plant
    uses) and the nominal ones (``K_s_n`` ..., the same values the
    controller uses).

    Parameters
    ----------
    params : dict, optional
        Overrides of those keys.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        Inputs ``theta_l``, ``omega_l``, ``theta_m``, ``T_L``; output
        ``delta_l`` (rad/s^2).
    """
    keys = (*PLANT_PARAMS, *NOMINAL_PARAMS)
    specs = {**PLANT_SPECS, **NOMINAL_SPECS}
    values = {**PLANT_PARAMS, **NOMINAL_PARAMS}
    values.update(check_params(params or {}, specs, where=name))
    kernel = Kernel(output=_perturbation_output, param_names=keys,
                    derive=_perturbation_arguments)
    return BlockSystem(kernel, params=values, param_specs=specs,
                       inputs=["theta_l", "omega_l", "theta_m", "T_L"],
                       outputs=["delta_l"], name=name)


def linear_plant(params: Mapping | None = None, name: str = "plant_lin",
                 inputs=("T_m", "T_L")) -> ct.StateSpace:
    """Exact linear state-space model of the plant (it is linear).

    Parameters
    ----------
    params : dict, optional
        Overrides of :data:`PLANT_PARAMS`.
    name : str, optional
        System name.
    inputs : pair of str, optional
        Input names (rename ``T_m`` to cut a loop open at the motor torque).

    Returns
    -------
    control.StateSpace
        Same inputs, outputs and states as :func:`plant`.

    Examples
    --------
    >>> import twomass_ctrl as tm
    >>> tm.linear_plant().A.shape
    (4, 4)
    """
    p = dict(PLANT_PARAMS)
    p.update(check_params(params or {}, PLANT_SPECS, where=name))
    a1, a2, b1, c1, c2, c3, b2 = model_coefficients(
        p["K_s"], p["J_m"], p["J_l"], p["B_m"], p["B_l"])
    A = [[0, 1, 0, 0], [a1, a2, b1, 0], [0, 0, 0, 1], [c1, 0, c2, c3]]
    B = [[0, 0], [0, -1 / p["J_l"]], [0, 0], [b2, 0]]
    C = np.vstack([np.eye(4), [-p["K_s"], 0, p["K_s"], 0]])
    D = np.zeros((5, 2))
    return ct.ss(A, B, C, D, inputs=list(inputs),
                 outputs=STATES + ["T_sp"], states=STATES, name=name)


def resonance_frequencies(params: Mapping | None = None
                          ) -> tuple[float, float]:
    """Anti-resonance and resonance frequencies of the undamped plant.

    Parameters
    ----------
    params : dict, optional
        Overrides of :data:`PLANT_PARAMS`.

    Returns
    -------
    omega_a, omega_r : float
        ``omega_a = sqrt(K_s/J_l)`` and ``omega_r = omega_a sqrt(1 +
        J_l/J_m)``, rad/s. ``omega_a`` is the zero pair of T_m -> omega_m,
        ``omega_r`` the pole pair of both T_m -> omega_m and T_m -> omega_l.

    Examples
    --------
    >>> import twomass_ctrl as tm
    >>> [round(w, 2) for w in tm.resonance_frequencies()]
    [13.48, 41.01]
    """
    p = dict(PLANT_PARAMS)
    p.update(check_params(params or {}, PLANT_SPECS))
    omega_a = math.sqrt(p["K_s"] / p["J_l"])
    return omega_a, omega_a * math.sqrt(1.0 + p["J_l"] / p["J_m"])
