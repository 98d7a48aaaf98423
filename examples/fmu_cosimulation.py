"""
Co-simulate the controller's FMU with a third-party drive model
================================================================

Export the PID as an FMI 2.0 co-simulation FMU (``tm.export_fmu``) and
run it, through fmpy, against a drive model written here with scipy only:
a two-mass drive whose motor torque follows the command through a
first-order current loop (0.5 ms) and whose load has Coulomb friction,
neither of which the toolbox's plant has. The master is ten lines: at
every sample ``t_k`` it sets the FMU's inputs from the drive, calls
``doStep(t_k, Ts)``, reads the torque command the FMU then holds and
integrates the drive over ``[t_k, t_k + Ts)`` with ``solve_ivp``.

Skipped (a message, exit status 0) without fmpy or a C compiler.

::

    python examples/fmu_cosimulation.py [out.png]
"""

import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

TS = 1e-3                  # the controller's sample period (s)
T_FINAL = 1.5              # s

# the "vendor's" drive: datasheet values, SI units
J_M, J_L = 0.02, 0.165     # motor and load inertia (kg m^2)
K_S = 30.0                 # shaft stiffness (N m/rad)
B_M, B_L = 0.002, 0.007    # viscous friction (N m s/rad)
TAU_I = 5e-4               # current (torque) loop time constant (s)
F_C = 0.05                 # load Coulomb friction (N m)
W_EPS = 1e-3               # its smoothing speed (rad/s)
LOAD_STEP = (1.0, 1.0)     # load torque step: time (s), size (N m)


def drive(t, x, T_cmd):
    """x = (theta_l, omega_l, theta_m, omega_m, T): the angles (rad),
    speeds (rad/s) and the motor's actual torque (N m)."""
    th_l, w_l, th_m, w_m, T = x
    T_sp = K_S * (th_m - th_l)
    T_L = LOAD_STEP[1] if t >= LOAD_STEP[0] else 0.0
    friction = F_C * np.tanh(w_l / W_EPS)
    return [w_l, (T_sp - B_L * w_l - friction - T_L) / J_L,
            w_m, (T - T_sp - B_M * w_m) / J_M, (T_cmd - T) / TAU_I]


def reference(t):
    """theta_ref = sin(2 pi t) rad and its first four derivatives."""
    w = 2 * np.pi
    s, c = np.sin(w * t), np.cos(w * t)
    return {"theta_ref": s, "theta_ref_dot": w * c,
            "theta_ref_ddot": -w**2 * s, "theta_ref_d3": -w**3 * c,
            "theta_ref_d4": w**4 * s}


def cosimulate(path):
    """Step the FMU at every sample against :func:`drive`."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    md = fmpy.read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
                    modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="pid")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    torque = next(v for v in md.modelVariables
                  if v.causality == "output" and v.name.endswith("_T_m"))
    x = np.zeros(5)
    rows = []
    for k in range(round(T_FINAL / TS)):
        t = k * TS
        signals = {**reference(t), "theta_l": x[0], "omega_l": x[1],
                   "theta_m": x[2], "omega_m": x[3]}
        fmu.setReal([v.valueReference for v in inputs],
                    [signals[v.name] for v in inputs])
        fmu.doStep(t, TS)                  # the sample at t_k
        T_cmd = fmu.getReal([torque.valueReference])[0]
        sol = solve_ivp(drive, (t, t + TS), x, args=(T_cmd,), rtol=1e-6,
                        atol=1e-9)
        rows.append((t, signals["theta_ref"], x[0], T_cmd, x[4]))
        x = sol.y[:, -1]
    fmu.terminate()
    fmu.freeInstance()
    return np.array(rows).T


def main(out=None):
    if out is None:
        # the gallery (docs/conf.py) runs this in examples/: keep the
        # source tree clean there; from a shell, write to the current folder
        out = (Path(tempfile.mkdtemp()) if "sphinx_gallery" in sys.modules
               else Path()) / "fmu_cosimulation.png"
    try:
        import fmpy  # noqa: F401
    except ImportError:
        print("fmu_cosimulation: skipped, fmpy is not installed (pip "
              "install fmpy, or twomass_ctrl[fmu])")
        return None
    if not any(shutil.which(cc) for cc in ("cc", "gcc", "clang")):
        print("fmu_cosimulation: skipped, no C compiler (cc, gcc or clang) "
              "to build the FMU's binary")
        return None
    import matplotlib.pyplot as plt

    import twomass_ctrl as tm
    with tempfile.TemporaryDirectory() as tmp:
        fx = tm.export_fmu(tm.pid_loop(drive=tm.DriveSpec(Ts=TS)), TS,
                           Path(tmp) / "pid.fmu")
        print(f"{fx.path.name}: {len(fx.names('input'))} inputs, "
              f"{len(fx.names('output'))} outputs, "
              f"{len(fx.names('parameter'))} parameters")
        t, ref, th_l, T_cmd, T = cosimulate(str(fx.path))
    err = ref - th_l
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True,
                             layout="constrained")
    axes[0].plot(t, ref, "k--", lw=1.2, label=r"reference $\theta_{ref}$")
    axes[0].plot(t, th_l, lw=1.2, label=r"load angle $\theta_l$")
    axes[0].set_ylabel("angle (rad)")
    axes[0].legend(loc="lower left")
    axes[1].plot(t, 1e3 * err, lw=1.0)
    axes[1].axvline(LOAD_STEP[0], color="0.6", ls=":", lw=1)
    axes[1].annotate(f"load step {LOAD_STEP[1]:g} N m",
                     (LOAD_STEP[0], 0), xytext=(4, 6),
                     textcoords="offset points", fontsize=8, color="0.3")
    axes[1].set_ylabel(r"error $\theta_{ref} - \theta_l$ (mrad)")
    axes[2].step(t, T_cmd, where="post", lw=1.0,
                 label="command (FMU output, held over each sample)")
    axes[2].plot(t, T, lw=1.0, label=f"motor torque (after the "
                 f"{TAU_I * 1e3:g} ms current loop)")
    axes[2].set_ylabel("torque (N m)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title(f"PID FMU (Ts = {TS * 1e3:g} ms) co-simulated with a "
                      "scipy two-mass drive\n(current-loop lag, Coulomb "
                      f"friction {F_C:g} N m on the load)", fontsize=10)
    fig.savefig(out, dpi=90)
    print(f"max |error| after 0.5 s: {np.abs(err[t >= 0.5]).max():.3g} rad; "
          f"wrote {Path(out).name}")
    return t, err


if __name__ == "__main__":
    main(*sys.argv[1:])
