"""Frequency-domain view of any closed loop, over the stiffness band.

Every loop of the toolbox (the SMC included) is linearised at rest with
``control.linearize``, names kept: the loop is cut at the motor torque,
the controller (every block but the plant) becomes ``K(s)`` from the four
plant states to ``T_m``, and the plant is the exact linear model
(:func:`twomass_ctrl.model.plant.linear_plant`) at each true ``K_s``. From them:

- the loop gain at the plant input ``L = -K P`` (cut at ``T_m``), its
  gain and phase margins, and the input sensitivity ``S = 1/(1 + L)``;
- the closed-loop disturbance response ``e_l / T_L`` (reference at rest);
- the closed-loop poles.

For the SMC this is the small-signal behaviour at rest: the switching term
contributes its slope ``k_m q_m 2/pi`` at ``s_m = 0`` with ``k_m = k_m0``
there (zero for Table 3's gains), and the SMDs their linear part. It says
nothing about large signals (a step, the saturation), which the time
domain shows.

A sampled loop is analysed as the sampled-data system it is: the loop is
cut at the sampled controller's held output (``T_m``, or ``T_m_cmd`` where
an actuator follows), the controller is its discrete-time linearisation
(:func:`twomass_ctrl.core.engine.discrete.linearize`: the samples, the delay
line, the speed estimators), the plant side (the plant and any
continuous block with states between the cut and the plant, such as the
torque loop's lag) is discretised exactly for the held cut signal
(``control.c2d``, zero-order hold), and every measure is that of the
discrete loop (``z = exp(j omega Ts)``, frequencies up to Nyquist, poles
inside the unit circle). The load torque is taken as held over a period
in the disturbance response.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..core.engine.discrete import is_sampled, linearize, rest_state
from ..core.sampled import SampledSystem
from ..paper import K_S_CHECKS
from .plant import PLANT_PARAMS, STATES, linear_plant

__all__ = ["LoopFrequency", "loop_frequency", "controller_lti",
           "DEFAULT_OMEGA", "frequency_response", "MODULUS_MARGIN",
           "sensitivity_bandwidth", "loop_measures"]

#: Frequency grid of the analysis (rad/s).
DEFAULT_OMEGA = np.logspace(-1, 4, 400)


#: The robustness bound of the bandwidth rules: ``max |S| <= 2`` (6 dB) at
#: the plant input on every K_s of the band, the usual modulus margin
#: (a disc of radius 1/2 around -1 kept free; Astrom and Hagglund).
MODULUS_MARGIN = 2.0


def _point(sys, w):
    """Where ``sys`` is evaluated at ``omega``: ``j omega``, or ``exp(j
    omega dt)`` for a discrete system."""
    return np.exp(1j * w * sys.dt) if sys.isdtime(strict=True) else 1j * w


def frequency_response(sys, omega):
    """``sys(j omega)`` (``sys(exp(j omega dt))`` for a discrete system) for
    every frequency, shape ``(nout, nin, nomega)``.

    One eigen-decomposition of ``A`` instead of one linear solve per
    frequency (python-control's evaluation; used as the fall-back when
    ``A`` is close to defective, eigenvector condition number > 1e10).
    The tests check it against python-control's ``sys(s)``.
    """
    w = np.asarray(omega, dtype=float)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C,
                                                        sys.D))
    if A.size == 0:
        return np.repeat(D[:, :, None], w.size, axis=2).astype(complex)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > 1e10:
        return np.asarray(sys(_point(sys, w)), dtype=complex).reshape(
            D.shape[0], D.shape[1], w.size)
    CV, VB = C @ V, np.linalg.solve(V, B)
    res = 1.0 / (_point(sys, w)[None, :] - lam[:, None])     # (n, nomega)
    return np.einsum("ik,kw,kj->ijw", CV, res, VB) + D[:, :, None]


def loop_measures(K, K_s_values, nominal=None, omega=None):
    """Stability, modulus margin and sensitivity bandwidth of a linear
    controller over true stiffnesses (what the bandwidth rules need, fast).

    Parameters
    ----------
    K : control.StateSpace
        Controller from the four plant states to ``T_m`` (negative feedback
        sign included: ``T_m = K x``), e.g. :func:`controller_lti`.
    K_s_values : sequence of float
        True stiffnesses (N m/rad).
    nominal : dict, optional
        Plant parameters besides ``K_s`` (default Table 2).
    omega : array, optional
        Frequencies (rad/s), default :data:`DEFAULT_OMEGA`.

    Returns
    -------
    degree : float
        Smallest stability degree over the band (1/s; <= 0: unstable).
    peak_S : float
        Largest ``|S|`` at the plant input over the band and frequencies.
    omega_B : float
        Smallest sensitivity bandwidth over the band: the first frequency
        where ``|S|`` reaches ``1/sqrt 2`` from below (rad/s; Skogestad and
        Postlethwaite's omega_B), where disturbance rejection ends.
    """
    if K.isdtime(strict=True):
        raise ValueError(f"loop_measures: {K.name!r} is discrete (dt = "
                         f"{K.dt!r}); the bandwidth rules design continuous "
                         "controllers (use loop_frequency for a sampled "
                         "loop)")
    w = DEFAULT_OMEGA if omega is None else np.asarray(omega, dtype=float)
    Ak, Bk, Ck, Dk = (np.asarray(m, dtype=float) for m in (K.A, K.B, K.C,
                                                            K.D))
    Kw = frequency_response(K, w)[0]                 # (4, nomega)
    degree, peak, wb = math.inf, 0.0, math.inf
    for k in K_s_values:
        P = linear_plant({**(nominal or {}), "K_s": float(k)})
        Ap, bp = np.asarray(P.A), np.asarray(P.B)[:, :1]
        nk = Ak.shape[0]
        Acl = np.block([[Ap + bp @ Dk, bp @ Ck], [Bk, Ak]]) if nk else \
            Ap + bp @ Dk
        degree = min(degree, -float(np.max(np.linalg.eigvals(Acl).real)))
        Pw = frequency_response(P[0:4, 0], w)[:, 0, :]    # (4, nomega)
        S = np.abs(1.0 / (1.0 - np.sum(Kw * Pw, axis=0)))
        peak = max(peak, float(S.max()))
        up = np.nonzero(S >= 1 / math.sqrt(2))[0]
        if up.size and up[0] > 0:
            i = up[0]                   # interpolate on log omega
            x0, x1 = np.log(w[i - 1]), np.log(w[i])
            y0, y1 = S[i - 1], S[i]
            f = (1 / math.sqrt(2) - y0) / (y1 - y0)
            wb = min(wb, float(np.exp(x0 + f * (x1 - x0))))
        else:
            wb = min(wb, float(w[0]) if up.size else math.inf)
    return degree, peak, wb


def sensitivity_bandwidth(loop, K_s_values=K_S_CHECKS, omega=None):
    """:func:`loop_measures` of any toolbox loop (linearised at rest)."""
    base = {k: v for k, v in dict(loop.params).items() if k in PLANT_PARAMS}
    base.pop("K_s", None)
    return loop_measures(controller_lti(loop), K_s_values, base, omega)


def _sides(loop):
    """``(controller blocks, plant-side blocks, cut signal)`` of a loop.

    Continuous loop: the plant alone is the plant side and the cut is
    ``T_m``. Sampled loop: the plant side also holds every continuous
    block with states (an actuator's lag), and the cut is what the
    controller side gives it, the held output of a sampled block."""
    subs = list(getattr(loop, "syslist", []))
    if not any(s.name == "plant" for s in subs):
        raise ValueError(f"loop {loop.name!r} has no subsystem named "
                         "'plant' to cut the loop at")
    if not is_sampled(loop):
        return [s for s in subs if s.name != "plant"], \
            [s for s in subs if s.name == "plant"], "T_m"
    plant_side = [s for s in subs if s.name == "plant" or (
        not isinstance(s, SampledSystem) and s.nstates
        and not isinstance(s, ct.InterconnectedSystem))]
    ctrl = [s for s in subs if all(s is not p for p in plant_side)]
    given = {y for s in ctrl for y in s.output_labels}
    cut = sorted({u for s in plant_side for u in s.input_labels} & given)
    if len(cut) != 1:
        raise ValueError(f"sampled loop {loop.name!r}: the plant side "
                         f"({', '.join(s.name for s in plant_side)}) reads "
                         f"{cut or 'nothing'} from the controller; the "
                         "analysis cuts the loop at one held signal")
    return ctrl, plant_side, cut[0]


def controller_lti(loop):
    """The loop's controller linearised at rest: ``control.StateSpace``
    from the plant states (``theta_l`` ... ``omega_m``) to the cut signal
    (``T_m``; continuous), or for a sampled loop its discrete-time model
    (``dt = Ts``) to the held signal the plant side reads (module notes).

    Raises
    ------
    ValueError
        If the loop has no subsystem named ``plant`` or its controller
        does not produce the cut signal from the plant's states.
    """
    ctrl_blocks, _, cut = _sides(loop)
    ext = [n for n in STATES + ["T_sp"] +
           list(loop.input_labels)
           if any(n in s.input_labels for s in ctrl_blocks)]
    ctrl = ct.interconnect(ctrl_blocks, inputs=ext, outputs=[cut],
                           check_unused=False, name="controller")
    # at rest: zero, or where the samples leave a sampled controller (its
    # speed estimators primed)
    x0 = rest_state(ctrl, params=dict(loop.params)) if is_sampled(ctrl) \
        else np.zeros(ctrl.nstates)
    lin = linearize(ctrl, x0, np.zeros(ctrl.ninputs),
                    params=dict(loop.params))
    K_s = dict(loop.params).get("K_s", PLANT_PARAMS["K_s"])
    # T_sp read by a controller is K_s (theta_m - theta_l) of the plant
    D = np.zeros((len(ext), 4))
    for i, n in enumerate(ext):
        if n in STATES:
            D[i, STATES.index(n)] = 1.0
        elif n == "T_sp":
            D[i, 0], D[i, 2] = -K_s, K_s
    return ct.ss(lin.A, lin.B @ D, lin.C, lin.D @ D, lin.dt, inputs=STATES,
                 outputs=[cut], name="controller_lin")


def _plant_side(loop, blocks, cut, params):
    """The plant side at ``params`` as a continuous LTI system from the
    cut signal and ``T_L`` to the plant states (the plant exact, other
    blocks linearised at rest)."""
    P = ct.ss(linear_plant(params)[0:4, :], inputs=["T_m", "T_L"],
              outputs=STATES, name="plant")
    others = [linearize(b, 0, 0, params=dict(loop.params)) for b in blocks
              if b.name != "plant"]
    if not others:
        return P
    return ct.interconnect([P, *others], inputs=[cut, "T_L"],
                           outputs=STATES, check_unused=False)


@dataclass
class LoopFrequency:
    """Result of :func:`loop_frequency` for one loop.

    Attributes
    ----------
    K_s : numpy.ndarray
        True stiffnesses (N m/rad).
    omega : numpy.ndarray
        Frequencies (rad/s).
    dist : numpy.ndarray
        ``|e_l / T_L|`` (rad/(N m)), shape ``(len(K_s), len(omega))``.
    sens : numpy.ndarray
        ``|S|`` at the plant input, same shape.
    gain_margin, phase_margin, crossover : numpy.ndarray
        Per ``K_s``: gain margin (factor), phase margin (deg), gain
        crossover (rad/s); inf or nan where undefined.
    poles : list of numpy.ndarray
        Closed-loop poles per ``K_s`` (in z for a sampled loop).
    dt : float
        0 for a continuous loop, else the sample period (s) of the
        discrete loop analysed; ``dist`` and ``sens`` are nan above its
        Nyquist frequency ``pi/dt``.
    """

    K_s: np.ndarray
    omega: np.ndarray
    dist: np.ndarray
    sens: np.ndarray
    gain_margin: np.ndarray
    phase_margin: np.ndarray
    crossover: np.ndarray
    poles: list = field(repr=False)
    dt: float = 0.0

    def _degrees(self):
        """Per ``K_s``: the stability degree (1/s), ``-max Re s`` or, in
        discrete time, ``-max ln|z| / dt`` (inf for poles at zero)."""
        if not self.dt:
            return [-float(np.max(p.real)) for p in self.poles]
        with np.errstate(divide="ignore"):
            return [-float(np.max(np.log(np.abs(p)))) / self.dt
                    for p in self.poles]

    @property
    def stable(self):
        """Per ``K_s``: every closed-loop pole in the open left half-plane
        (inside the unit circle for a sampled loop)."""
        return np.array([d > 0 for d in self._degrees()])

    @property
    def worst_degree(self):
        """Smallest stability degree over the band (1/s)."""
        return float(min(self._degrees()))


#: Points of the dense grid on which a sampled loop's margins are found
#: (python-control's polynomial method is ill-conditioned for a discrete
#: loop with poles near z = 1, and its own fall-back grid is coarse).
MARGIN_POINTS = 5000


def _margins(L, dt):
    """Gain margin (factor), phase margin (deg) and gain crossover (rad/s)
    of the loop gain ``L`` (inf or nan where undefined). Continuous:
    python-control's ``stability_margins``; discrete: the same on
    ``L(exp(j omega dt))`` over :data:`MARGIN_POINTS` frequencies from
    1e-2 rad/s to just below Nyquist."""
    if dt:
        w = np.logspace(-2, np.log10(0.999 * math.pi / dt), MARGIN_POINTS)
        L = ct.frd(frequency_response(L, w)[0, 0], w, smooth=True)
    g, p, _, _, c, _ = ct.stability_margins(L, returnall=False)
    return (g if g is not None else math.inf,
            p if p is not None else math.nan,
            c if c is not None else math.nan)


def loop_frequency(loop, K_s_values=K_S_CHECKS, omega=None,
                   params=None):
    """The loop's frequency-domain analysis over true stiffnesses.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A toolbox loop (or one with a subsystem ``plant`` and a ``T_m``).
    K_s_values : sequence of float, optional
        True stiffnesses (N m/rad).
    omega : array, optional
        Frequencies (rad/s), default :data:`DEFAULT_OMEGA`.
    params : dict, optional
        True plant parameters besides ``K_s`` (default the loop's).

    Returns
    -------
    LoopFrequency
    """
    w = DEFAULT_OMEGA if omega is None else np.asarray(omega, dtype=float)
    K = controller_lti(loop)
    _, plant_blocks, cut = _sides(loop)
    dt = float(K.dt) if K.isdtime(strict=True) else 0.0
    Kfb = ct.ss(K.A, K.B, np.vstack([K.C, np.zeros_like(K.C)]),
                np.vstack([K.D, np.zeros_like(K.D)]), K.dt, inputs=STATES,
                outputs=[cut, "T_L"])
    base = {k: v for k, v in dict(loop.params).items() if k in PLANT_PARAMS}
    base.update(params or {})
    above = w > math.pi / dt if dt else np.zeros(w.size, dtype=bool)
    dist, sens, gm, pm, wc, poles = [], [], [], [], [], []
    for k in K_s_values:
        P = _plant_side(loop, plant_blocks, cut, {**base, "K_s": float(k)})
        if dt:
            # exact for the held cut signal (and a held load torque)
            P = ct.c2d(P, dt, method="zoh")
        cl = ct.feedback(P, Kfb, sign=1)
        poles.append(np.asarray(cl.poles()))
        dist.append(np.where(above, np.nan,
                             np.abs(frequency_response(cl, w)[0, 1])))
        L = -K * P[:, 0]
        sens.append(np.where(above, np.nan, np.abs(
            1.0 / (1.0 + frequency_response(L, w)[0, 0]))))
        g, p, c = _margins(L, dt)
        gm.append(g)
        pm.append(p)
        wc.append(c)
    return LoopFrequency(np.asarray(K_s_values, dtype=float), w,
                         np.array(dist), np.array(sens), np.array(gm),
                         np.array(pm), np.array(wc), poles, dt)
