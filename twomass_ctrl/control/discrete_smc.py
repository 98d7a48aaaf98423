"""The sliding-mode controller designed for a sampled drive (``smc-discrete``).

The paper's controller is designed in continuous time; sampled at a real
drive's rate with encoders, its explicit laws lose the load (the study,
:mod:`twomass_ctrl.studies.study`). :func:`smc_discrete_design` chooses every gain
of the *implicit* loop (:func:`twomass_ctrl.control.smc_loop.smc_loop` with
``discretization='implicit'``) from the drive's sample period, delay and
encoder resolution and the controller's nominal model, by the rule below;
:func:`smc_discrete_loop` builds it. No search is involved.

With exact sensors (no encoders, no noise) nothing below binds: the design
is the tuned preset's gains with the implicit laws over a horizon of at
least :data:`EXACT_HORIZON` samples (measured: 1.0e-4 rad on ks22 at 4 kHz
with one sample of delay, under 0.3 % of the torque's power above 50 Hz).
With encoders (or noise) the rule below sizes the loops for the noise.

Why a noise budget. The controller differentiates the load angle four
times on its way to the torque: the speed estimate (an angle difference),
``u_l`` (Eq. 14 reads ``omega_l``), ``u_l'`` and ``u_l''`` (the two SMDs),
and the lower law's damping. A quantised angle (count ``q = 2 pi/N``,
rms ``sigma_q = q/sqrt 12``) becomes, through four first-order filters of
time constant ``T``, a torque noise of about ``J_m sigma_q/(b1n T^4)``. The
rule sizes that ``T`` for an allowed rms torque noise :data:`NOISE_TORQUE`:

1. ``T_N = (J_m_n sigma_q / (b1n N_T))^(1/4)``; the speed estimator's
   filter ``tau_f = 0.36 T_N``, the SMPE's and SMDs' filters
   ``tau_1 = tau_2 = tau_3 = 2.4 T_N`` (the two factors calibrated on the
   reference drive, :data:`TAU_FACTORS`);
2. the laws' implicit horizon ``H = ((delay + 1/2) Ts + tau_f)/0.37``:
   the lower loop is a first-order loop behind the delay, the half sample
   of the angle difference and the speed filter, critically damped at
   ``k L = 1/e`` (:func:`twomass_ctrl.control.smc.implicit_horizon` without the
   estimator's lag);
3. ``lambda_m = 1/H``: both lower-loop poles at ``1/H``;
4. ``k_l = lambda_l = min(0.25/tau_d, sqrt((K_s_n - dK)/J_l_n))``: the
   upper loop four times slower than the estimators it reads, and below
   the lowest anti-resonance of the stiffness band (``dK`` =
   :data:`STIFFNESS_UNCERTAINTY`);
5. the SMPE's and SMDs' bounds ``k_o pi/2`` at twice the largest
   ``delta_l``, ``u_l'``, ``u_l''`` of the reference classes
   (:data:`REFERENCE_BOUNDS`): the implicit injection is then a rate
   limiter just above the true derivative, which passes the signal and
   caps the noise;
6. ``k_m0 = 2 (dK/J_m_n) twist_max``, ``k_m1 = k_m3 = 0``: twice the
   true bound of the lower loop's perturbation (Eq. 11 with the stiffness
   error ``dK`` on the largest twist), a constant bound on the switching
   term's noise.

What it gives (measured, ``tests/test_discrete_smc.py``, the notebook
05 and the README's study): on the reference drive
(:data:`twomass_ctrl.model.drive.REFERENCE_DRIVE`) the load is kept on every
scenario and over K_s 21-39 with a smooth torque (under 1 % of its power
above 50 Hz, never at the limit), but the true load error is about 1e-2
rad once settled, far from the paper's 2e-4 rad band: the quantisation
noise through the four-fold derivative chain forces the loops this slow
(with exact angles the same structure reaches 3e-4 rad). The rule is the
design an engineer can use without a search; the comparison report sets
it beside the linear designs on the same drive.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

from ..core.blocks import check_params
from ..model.drive import DriveSpec
from ..model.plant import NOMINAL_PARAMS, NOMINAL_SPECS, nominal_coefficients
from ..paper import K_S_RANGE, LOAD_TORQUE_AMPLITUDE, TABLE2
from .smc import implicit_horizon
from .smc_loop import smc_gains, smc_loop

__all__ = ["NOISE_TORQUE", "TAU_FACTORS", "STIFFNESS_UNCERTAINTY",
           "EXACT_HORIZON",
           "REFERENCE_BOUNDS", "DiscreteSMCDesign", "smc_discrete_design",
           "smc_discrete_loop", "speed_error_bound"]

#: The allowed rms torque noise of the rule (N m): 0.3 N m put the
#: reference drive's torque just over 1 % high-frequency power (1.0 to
#: 1.2 %), 0.2 N m within it (0.50 to 0.54 %).
NOISE_TORQUE = 0.2

#: ``(speed filter, estimator filters)`` as multiples of ``T_N``: the best
#: point of a grid on the reference drive (smooth torque, smallest error).
TAU_FACTORS = (0.36, 2.4)

#: The stiffness uncertainty the design covers (N m/rad): the paper's band
#: 21-39 around its nominal 30.
STIFFNESS_UNCERTAINTY = max(TABLE2["K_s"] - K_S_RANGE[0],
                            K_S_RANGE[1] - TABLE2["K_s"])

#: The largest ``|delta_l|`` (rad/s^2), ``|u_l'|`` (rad/s) and ``|u_l''|``
#: (rad/s^2) the reference classes ask for: the 1 rad, 1 Hz sine with the
#: paper's load torque and the trajectory generator's steps
#: (``piecewise-limited``), measured on the implicit loop with exact states
#: at 4 kHz (``tests/test_discrete_smc.py`` measures them again).
REFERENCE_BOUNDS = {"delta_l": 64.5, "u_l_dot": 44.8, "u_l_ddot": 1980.0}

#: The implicit laws' shortest horizon with exact sensors (samples): the
#: deadbeat ``H = Ts`` puts 99 % of the torque's power above 50 Hz at 4
#: kHz (it leaves out the plant's dynamics within the sample); 4 samples,
#: the one-sample delay's horizon, keeps it below 1 % from 50 us to 0.25 ms.
EXACT_HORIZON = 4.0

#: The largest shaft twist of the reference classes (rad): the load's
#: inertia on the sine's acceleration plus the load torque, on the softest
#: shaft of the band.
REFERENCE_TWIST = (TABLE2["J_l"] * (2 * math.pi) ** 2
                   + LOAD_TORQUE_AMPLITUDE) / K_S_RANGE[0]


def speed_error_bound(counts: int, Ts: float, tau: float = 0.0) -> tuple:
    """Quantisation error of the backward-difference speed estimate
    (:func:`twomass_ctrl.model.drive.speed_estimate`), ``(worst, rms)`` in rad/s.

    A reading is within ``q/2`` of the angle (``q = 2 pi/counts``), so one
    difference is within ``q/Ts``; the filter's exact step passes
    ``alpha = 1 - exp(-Ts/tau)`` of it (``alpha = 1`` without filter):
    worst case ``alpha q/Ts``, and for a uniform rounding error (rms
    ``q/sqrt 12``) an rms of ``(q/sqrt 12)/Ts alpha sqrt(2/(2 - alpha))``.
    The filter adds a lag error of about ``a (Ts/2 + tau)`` for an
    acceleration ``a``.
    """
    q = 2 * math.pi / counts
    alpha = -math.expm1(-Ts / tau) if tau > 0 else 1.0
    return (alpha * q / Ts,
            q / math.sqrt(12) / Ts * alpha * math.sqrt(2 / (2 - alpha)))


@dataclass(frozen=True)
class DiscreteSMCDesign:
    """The rule's result for one drive.

    Attributes
    ----------
    gains : dict
        Every SMC and estimator gain (:func:`twomass_ctrl.control.smc_loop.smc_gains`).
    horizon : float
        The implicit laws' horizon (samples).
    speed_filter : float
        The speed estimators' filter (s).
    T_N : float
        The noise time constant of the rule (s); 0 with exact sensors.
    drive : DriveSpec
        The drive with the design's speed filter.
    """

    gains: dict
    horizon: float
    speed_filter: float
    T_N: float
    drive: DriveSpec


def smc_discrete_design(drive: DriveSpec, nominal: Mapping | None = None
                        ) -> DiscreteSMCDesign:
    """The implicit SMC's gains for a sampled drive (module notes: the rule).

    Parameters
    ----------
    drive : DriveSpec
        A sampled drive (``Ts`` given). With exact sensors (no encoders,
        no noise) no noise budget binds: the design is the tuned preset's
        gains with the implicit laws over a horizon of at least
        :data:`EXACT_HORIZON` samples.
    nominal : dict, optional
        The controller's nominal model (``*_n`` keys, default Table 2).

    Returns
    -------
    DiscreteSMCDesign

    Raises
    ------
    ValueError
        For a drive without a sample period.
    """
    if not isinstance(drive, DriveSpec) or drive.Ts is None:
        raise ValueError(f"drive = {drive!r}: the discrete SMC is designed "
                         "for a sampled drive; give DriveSpec(Ts=...)")
    n = dict(NOMINAL_PARAMS)
    n.update(check_params(nominal or {}, NOMINAL_SPECS, where="nominal"))
    if not drive.sensors:
        # exact sensors: no noise budget binds; the tuned gains with the
        # implicit laws over at least EXACT_HORIZON samples
        gains = smc_gains("tuned")
        gains["T_max"] = min(gains["T_max"], drive.T_max)
        return DiscreteSMCDesign(
            gains, max(EXACT_HORIZON, implicit_horizon(drive.delay)),
            drive.speed_filter, 0.0, drive)
    b1n = nominal_coefficients(n)["b1n"]
    counts = drive.encoder_counts or 2 ** 53
    # the reading's rms error: the rounding and the encoder noise
    sigma_q = math.hypot(2 * math.pi / counts / math.sqrt(12),
                         drive.noise_std)
    T_N = (n["J_m_n"] * sigma_q / (b1n * NOISE_TORQUE)) ** 0.25
    tau_f, tau_d = TAU_FACTORS[0] * T_N, TAU_FACTORS[1] * T_N
    H = ((drive.delay + 0.5) * drive.Ts + tau_f) / 0.37
    dK = STIFFNESS_UNCERTAINTY
    upper = min(0.25 / tau_d, math.sqrt((n["K_s_n"] - dK) / n["J_l_n"]))
    to_k = 2.0 / math.pi                          # bound K = k_o pi/2
    gains = {"preset": "tuned", "lambda_m": 1.0 / H, "k_l": upper,
             "lambda_l": upper, "tau_1": tau_d, "tau_2": tau_d,
             "tau_3": tau_d,
             "k_o1": 2 * REFERENCE_BOUNDS["delta_l"] * to_k,
             "k_o2": 2 * REFERENCE_BOUNDS["u_l_dot"] * to_k,
             "k_o3": 2 * REFERENCE_BOUNDS["u_l_ddot"] * to_k,
             "k_m0": 2 * dK / n["J_m_n"] * REFERENCE_TWIST, "k_m1": 0.0,
             "k_m3": 0.0}
    if math.isfinite(drive.T_max):
        gains["T_max"] = drive.T_max
    return DiscreteSMCDesign(smc_gains(gains), H / drive.Ts, tau_f, T_N,
                             dataclasses.replace(drive, speed_filter=tau_f))


def smc_discrete_loop(drive: DriveSpec, nominal: Mapping | None = None, *,
                      plant_block=None, name: str = "smc_discrete"):
    """The implicit SMC designed for ``drive`` by
    :func:`smc_discrete_design`, on that drive (its speed estimators with
    the design's filter: the estimator is the controller's software).

    Returns
    -------
    control.InterconnectedSystem
        As :func:`twomass_ctrl.control.smc_loop.smc_loop`; ``loop.design`` holds the
        :class:`DiscreteSMCDesign`.
    """
    d = smc_discrete_design(drive, nominal)
    loop = smc_loop(d.gains, nominal=nominal, drive=d.drive,
                    discretization="implicit", horizon=d.horizon,
                    plant_block=plant_block, name=name)
    loop.design = d
    return loop
