"""A drive described once, in a TOML file: plant, nominal model, drive,
requirements and duty.

The file answers "which controller for *my* drive?" without code: every
field has a unit, a default and a checked range (:data:`FIELDS`), and an
error names the file, the line, the field and the allowed range. Read it
with :func:`load_drive_file` (the standard library's ``tomllib``); the
result, :class:`DriveFile`, gives what the rest of the toolbox takes:
the true plant's params and its stiffness range, the nominal model
(``*_n`` keys), a :class:`~twomass_ctrl.model.drive.DriveSpec`, the
requirements and the duty's scenarios.

A minimal file is one line (everything else takes the paper's plant on
the report's ideal 100 N m drive). Two files ship with the toolbox
(:data:`SHIPPED_DRIVES`, in ``twomass_ctrl/drives/``; a name stands for
its file wherever a drive file is taken, and ``twomass-ctrl drive-file
NAME`` prints one to start from): ``paper_reference`` (Table 2's plant on
the reference drive, :data:`twomass_ctrl.model.drive.REFERENCE_DRIVE`: the
default report's drive) and ``conveyor_1khz`` (a lighter, stiffer drive
at 1 kHz with 4096-count encoders)::

    name = "my drive"

    [plant]          # the true plant
    J_m = 0.01       # kg m^2
    K_s = 30.0       # N m/rad
    K_s_range = [24.0, 36.0]

    [nominal]        # what the controller may know (default: the plant)

    [drive]
    Ts = 1e-3        # s; 0: continuous time
    encoder_counts = 4096

    [requirements]
    band = 5e-4      # rad

    [duty]
    reference_amplitude = 0.5   # rad

Sections and fields (units in :data:`FIELDS`):

* ``[plant]``: ``J_m``, ``J_l``, ``K_s``, ``B_m``, ``B_l``, ``K_s_range``
  (the stiffness's interval, ends included), Coulomb friction ``F_c_m``,
  ``F_c_l`` and the backlash half-width ``backlash``;
* ``[nominal]``: ``J_m``, ``J_l``, ``K_s``, ``B_m``, ``B_l`` (default the
  plant's, friction and backlash unknown to the controller);
* ``[drive]``: ``Ts``, ``delay``, ``encoder_counts``,
  ``motor_encoder_counts``, ``noise_std``, ``T_max``, ``slew_rate``,
  ``tau_torque``;
* ``[requirements]``: ``band``, ``settling_time``, ``smooth_hf_limit``,
  ``limit_share``;
* ``[duty]``: ``reference_amplitude``, ``reference_frequency``,
  ``step_times``, ``step_levels``, ``a_max``, ``j_max``, ``s_max`` (the
  trajectory generator's limits), ``load_torque_amplitude``,
  ``load_torque_frequency``, ``duration``.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from ..core.sampled import MAX_DELAY
from ..model.drive import DEFAULT_T_MAX, DriveSpec
from ..model.plant import plant
from ..model.signals import (
    sine_load_torque,
    sine_reference,
    staircase_reference,
    trajectory_reference,
)
from ..paper import (
    K_S_RANGE,
    LOAD_TORQUE_AMPLITUDE,
    LOAD_TORQUE_FREQUENCY,
    TABLE2,
    TRACKING_BAND,
    TRACKING_CLAIM_TIME,
)
from .requirements import LIMIT_SHARE, SMOOTH_HF_LIMIT, Requirements
from .scenarios import STAIRCASE, Scenario

__all__ = ["Field", "FIELDS", "DriveFile", "Duty", "SHIPPED_DRIVES",
           "shipped_drive", "load_drive_file", "drive_file_text"]

class Field(NamedTuple):
    """One field of a drive file: unit, default, range and meaning.

    ``kind`` is ``'float'``, ``'int'``, ``'pair'`` (two increasing
    floats), ``'list'`` (floats) or ``'str'``; ``low``/``high`` bound a
    number (``open_low``: the bound itself excluded); ``None`` as a
    default means "not set" (``[nominal]``: the plant's value).
    """

    unit: str
    default: object
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False
    kind: str = "float"
    doc: str = ""


_POS = dict(low=0.0, open_low=True)
_NONNEG = dict(low=0.0)
_PLANT_DOCS = {"J_m": ("kg m^2", "motor inertia"),
               "J_l": ("kg m^2", "load inertia"),
               "K_s": ("N m/rad", "shaft stiffness"),
               "B_m": ("N m s/rad", "motor viscous friction"),
               "B_l": ("N m s/rad", "load viscous friction")}

#: Every section's fields (:class:`Field`): the one home of the file's
#: units, defaults and ranges.
FIELDS = {
    "": {"name": Field("", "drive", kind="str", doc="the drive's name"),
         "description": Field("", "", kind="str", doc="one line about it")},
    "plant": {
        **{k: Field(u, TABLE2[k], high=1e9, doc=d,
                    **(_POS if k[0] != "B" else _NONNEG))
           for k, (u, d) in _PLANT_DOCS.items()},
        "K_s_range": Field("N m/rad", list(K_S_RANGE), kind="pair",
                           **_POS, high=1e9,
                           doc="the interval of the true stiffness"),
        "F_c_m": Field("N m", 0.0, **_NONNEG, high=1e6,
                       doc="motor Coulomb friction"),
        "F_c_l": Field("N m", 0.0, **_NONNEG, high=1e6,
                       doc="load Coulomb friction"),
        "backlash": Field("rad", 0.0, **_NONNEG, high=0.5,
                          doc="backlash half-width of the shaft"),
    },
    "nominal": {k: Field(u, None, high=1e9, doc="nominal " + d,
                         **(_POS if k[0] != "B" else _NONNEG))
                for k, (u, d) in _PLANT_DOCS.items()},
    "drive": {
        "Ts": Field("s", 0.0, **_NONNEG, high=0.1,
                    doc="controller sample period (0: continuous)"),
        "delay": Field("samples", 0, **_NONNEG, high=MAX_DELAY, kind="int",
                       doc="computation delay"),
        "encoder_counts": Field("counts/rev", 0, **_NONNEG, high=2 ** 53,
                                kind="int",
                                doc="load encoder (0: exact angles)"),
        "motor_encoder_counts": Field("counts/rev", 0, **_NONNEG,
                                      high=2 ** 53, kind="int",
                                      doc="motor encoder (0: as the load's)"),
        "noise_std": Field("rad", 0.0, **_NONNEG, high=2 * math.pi,
                           doc="encoder noise per sample"),
        "T_max": Field("N m", DEFAULT_T_MAX, **_POS,
                       doc="motor torque limit (inf: none)"),
        "slew_rate": Field("N m/s", math.inf, **_POS,
                           doc="torque slew-rate limit (needs tau_torque)"),
        "tau_torque": Field("s", 0.0, **_NONNEG, high=1.0,
                            doc="torque-loop time constant"),
    },
    "requirements": {
        "band": Field("rad", TRACKING_BAND, **_POS, high=10.0,
                      doc="largest |e_l| once settled"),
        "settling_time": Field("s", TRACKING_CLAIM_TIME, **_POS, high=100.0,
                               doc="settling time after the start and "
                               "after each step"),
        "smooth_hf_limit": Field("fraction", SMOOTH_HF_LIMIT, **_POS,
                                 high=1.0, doc="largest share of T_m power "
                                 "above 50 Hz"),
        "limit_share": Field("fraction", LIMIT_SHARE, **_NONNEG, high=1.0,
                             doc="largest share of the settled time at "
                             "the torque limit"),
    },
    "duty": {
        "reference_amplitude": Field("rad", 1.0, **_NONNEG, high=1e3,
                                     doc="sine reference amplitude"),
        "reference_frequency": Field("Hz", 1.0, **_POS, high=1e3,
                                     doc="sine reference frequency"),
        "step_times": Field("s", list(STAIRCASE[0]), kind="list",
                            **_NONNEG, high=1e4,
                            doc="start times of the steps"),
        "step_levels": Field("rad", list(STAIRCASE[1]), kind="list",
                             high=1e4, low=-1e4,
                             doc="set points, one more than the times"),
        "a_max": Field("rad/s^2", None, **_POS,
                       doc="trajectory acceleration limit (default half "
                       "the torque on the rigid inertia)"),
        "j_max": Field("rad/s^3", math.inf, **_POS,
                       doc="trajectory jerk limit"),
        "s_max": Field("rad/s^4", math.inf, **_POS,
                       doc="trajectory snap limit"),
        "load_torque_amplitude": Field("N m", LOAD_TORQUE_AMPLITUDE,
                                       low=-1e6, high=1e6,
                                       doc="sine load torque amplitude"),
        "load_torque_frequency": Field("Hz", LOAD_TORQUE_FREQUENCY,
                                       **_NONNEG, high=1e3,
                                       doc="sine load torque frequency"),
        "duration": Field("s", 5.0, **_POS, high=600.0,
                          doc="length of every run"),
    },
}


@dataclass(frozen=True)
class Duty:
    """What the drive is asked to do (``[duty]``, units in
    :data:`FIELDS`)."""

    reference_amplitude: float = 1.0
    reference_frequency: float = 1.0
    step_times: tuple = STAIRCASE[0]
    step_levels: tuple = STAIRCASE[1]
    a_max: float | None = None
    j_max: float = math.inf
    s_max: float = math.inf
    load_torque_amplitude: float = LOAD_TORQUE_AMPLITUDE
    load_torque_frequency: float = LOAD_TORQUE_FREQUENCY
    duration: float = 5.0


@dataclass(frozen=True)
class DriveFile:
    """A drive file, read and checked (:func:`load_drive_file`).

    Attributes
    ----------
    name, description : str
    plant : dict
        The true plant's params (``K_s`` ... ``B_l``).
    K_s_range : tuple of float
        Interval of the true stiffness (N m/rad).
    friction : dict
        ``F_c_m``, ``F_c_l`` (N m): Coulomb friction, 0 for none.
    backlash : float
        Shaft backlash half-width (rad).
    nominal : dict
        The controller's model (``*_n`` keys).
    drive : DriveSpec
    requirements : twomass_ctrl.run.requirements.Requirements
    duty : Duty
    key : str
        SHA-256 of the file's content: what a cached design is filed under.
    path : str
        Where it was read from (``'<text>'`` for a string).
    text : str
        The file's content (what a design search in another process reads).
    """

    name: str
    description: str
    plant: dict
    K_s_range: tuple
    friction: dict
    backlash: float
    nominal: dict
    drive: DriveSpec
    requirements: Requirements
    duty: Duty
    key: str
    path: str
    text: str = field(default="", repr=False)

    @property
    def nonlinear(self) -> bool:
        """Whether the plant has friction or backlash beyond the viscous."""
        return self.backlash > 0 or any(v > 0 for v in self.friction.values())

    def plant_block(self):
        """The true plant block (None: the toolbox's linear default, which
        every loop builds itself)."""
        if not self.nonlinear:
            return None
        fr = {k: v for k, v in self.friction.items() if v > 0}
        return plant(self.plant, friction=fr or None,
                     backlash=self.backlash or None)

    def K_s_values(self, n: int = 3) -> tuple:
        """``n`` stiffnesses evenly over ``K_s_range``, ends included
        (one if the range is a point)."""
        lo, hi = self.K_s_range
        if lo == hi:
            return (float(lo),)
        return tuple(float(lo + (hi - lo) * i / (n - 1)) for i in range(n))

    def trajectory_limits(self) -> dict:
        """The duty's limits for
        :func:`~twomass_ctrl.model.signals.trajectory_reference`;
        ``a_max`` defaults to half the torque on the rigid inertia."""
        d = self.duty
        a = d.a_max
        if a is None:
            T = self.drive.T_max if math.isfinite(self.drive.T_max) else \
                DEFAULT_T_MAX
            a = 0.5 * T / (self.nominal["J_m_n"] + self.nominal["J_l_n"])
        return {"a_max": a, "j_max": d.j_max, "s_max": d.s_max}

    @property
    def paper_plant(self) -> bool:
        """Whether plant, stiffness range and nominal model are the paper's
        (Table 2, Section V's ``K_s`` range, no friction or backlash): the
        plant the shipped presets were designed for."""
        return (self.plant == dict(TABLE2) and not self.nonlinear
                and self.K_s_range == tuple(K_S_RANGE)
                and self.nominal == {k + "_n": v for k, v in TABLE2.items()})

    def ideal(self) -> DriveFile:
        """The same file on the ideal drive: its ``[drive]`` section cut to
        the torque limit (continuous time, no delay, exact sensors), a
        file of its own (its own key, so its own cached design)."""
        lines, out, skip = self.text.splitlines(), [], False
        if self.drive.Ts is None and not any(
                re.match(r"\s*\[drive\]", v) for v in lines):
            return self                  # already ideal, with the default
        for line in lines:
            head = re.match(r"\s*\[([^\]]*)\]", line)
            if head:
                skip = head.group(1).strip() == "drive"
                if skip:
                    out.append("[drive]")
                    if math.isfinite(self.drive.T_max):
                        out.append(f"T_max = {self.drive.T_max!r}")
                    continue
            if not skip:
                out.append(line)
        df = drive_file_text("\n".join(out) + "\n", f"{self.path} (ideal)")
        if df.drive != DriveSpec(T_max=self.drive.T_max):
            raise ValueError(f"{self.path}: the drive is not in a [drive] "
                             "section of its own (dotted keys?), so its "
                             "ideal drive cannot be written: move it there")
        return df

    def scenarios(self) -> dict:
        """The duty as scenarios at the plant's ``K_s``: ``'sine'`` (the
        sine reference against the load torque), ``'steps'`` (the set
        points through the trajectory generator, a settling time per
        step) and ``'steps-ideal'`` (the same set points as ideal steps:
        the stress row)."""
        d = self.duty
        load = lambda: sine_load_torque(d.load_torque_amplitude,
                                        d.load_torque_frequency)
        params = dict(self.plant)
        limits = self.trajectory_limits()
        steps = (tuple(d.step_times), tuple(d.step_levels))
        return {
            "sine": Scenario(
                "sine", f"theta_ref = {d.reference_amplitude:g} sin(2 pi "
                f"{d.reference_frequency:g} t), T_L = "
                f"{d.load_torque_amplitude:g} sin(2 pi "
                f"{d.load_torque_frequency:g} t)",
                lambda: sine_reference(d.reference_amplitude,
                                       d.reference_frequency),
                load, params=dict(params), t_final=d.duration),
            "steps": Scenario(
                "steps", "the set points through the trajectory generator "
                f"(a_max = {limits['a_max']:.3g} rad/s^2)",
                lambda: trajectory_reference(*steps, **limits), load,
                params=dict(params), t_final=d.duration),
            "steps-ideal": Scenario(
                "steps-ideal", "the set points as ideal steps (stress row)",
                lambda: staircase_reference(*steps), load,
                params=dict(params), t_final=d.duration),
        }


# ------------------------------------------------------------- reading
def _line_of(text, section, key):
    """1-based line of ``key = ...`` in ``[section]`` (0: not found)."""
    current = ""
    for i, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        m = re.match(r"\[\s*([A-Za-z0-9_.-]+)\s*\]", s)
        if m:
            current = m.group(1)
        elif current == section and re.match(
                rf"{re.escape(key)}\s*=", s):
            return i
        elif section == "" and current == "" and re.match(
                rf"{re.escape(key)}\s*=", s):
            return i
    return 0


def _where(path, text, section, key):
    line = _line_of(text, section, key) if key else 0
    name = f"{section}.{key}" if section and key else (key or section)
    return f"{path}{f':{line}' if line else ''}: {name}"


def _range_text(f):
    lo = "" if f.low == -math.inf else (
        f"> {f.low:g}" if f.open_low else f">= {f.low:g}")
    hi = "" if f.high == math.inf else f"<= {f.high:g}"
    return " and ".join(p for p in (lo, hi) if p) or "any number"


def _number(v, f, where):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{where} = {v!r} must be a number "
                         f"({f.unit}, {_range_text(f)})")
    v = float(v)
    if math.isnan(v):
        raise ValueError(f"{where} = nan must be a number ({f.unit}, "
                         f"{_range_text(f)})")
    low_ok = v > f.low if f.open_low else v >= f.low
    # inf is accepted where the range is open above (a limit "none")
    if not low_ok or v > f.high or (math.isinf(v) and f.high != math.inf):
        raise ValueError(f"{where} = {v:g} is out of range: must be "
                         f"{_range_text(f)} {f.unit}".rstrip())
    return v


def _value(v, f, where):
    if f.kind == "str":
        if not isinstance(v, str):
            raise ValueError(f"{where} = {v!r} must be text")
        return v
    if f.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{where} = {v!r} must be a whole number "
                             f"({f.unit}, {_range_text(f)})")
        _number(v, f, where)
        return int(v)
    if f.kind in ("pair", "list"):
        if not isinstance(v, list) or (f.kind == "pair" and len(v) != 2):
            what = "two numbers [low, high]" if f.kind == "pair" else \
                "a list of numbers"
            raise ValueError(f"{where} = {v!r} must be {what} ({f.unit})")
        vals = [_number(x, f, where) for x in v]
        if f.kind == "pair" and vals[0] > vals[1]:
            raise ValueError(f"{where} = {v!r}: low must not exceed high")
        return tuple(vals)
    return _number(v, f, where)


def _section(data, text, path, section):
    fields = FIELDS[section]
    given = data if section == "" else data.get(section, {})
    if not isinstance(given, dict):
        raise ValueError(f"{_where(path, text, '', section)} must be a "
                         f"table [{section}]")
    out = {}
    for key, v in given.items():
        if section == "" and key in FIELDS and key != "":
            continue                               # a [section]
        if key not in fields:
            raise ValueError(
                f"{_where(path, text, section, key)}: unknown field; "
                f"known in {'the top level' if not section else f'[{section}]'}"
                f": {', '.join(fields)}")
        out[key] = _value(v, fields[key], _where(path, text, section, key))
    return {k: out.get(k, f.default) for k, f in fields.items()}


# C901: one check per table of the drive file
def drive_file_text(text: str, path: str = "<text>") -> DriveFile:  # noqa: C901
    """A drive file from its TOML text (:func:`load_drive_file`).

    Length: the file's sections in order, each field read and checked with its
    place in the file.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    for key in data:
        if key not in FIELDS[""] and key not in FIELDS:
            raise ValueError(
                f"{_where(path, text, '', key)}: unknown section or field; "
                f"known: {', '.join([*FIELDS[''], *list(FIELDS)[1:]])}")
    s = {sec: _section(data, text, path, sec) for sec in FIELDS}
    p = s["plant"]
    plant = {k: p[k] for k in _PLANT_DOCS}
    lo, hi = p["K_s_range"]
    if not lo <= plant["K_s"] <= hi:
        raise ValueError(f"{_where(path, text, 'plant', 'K_s')} = "
                         f"{plant['K_s']:g} N m/rad must lie in K_s_range "
                         f"[{lo:g}, {hi:g}]")
    nominal = {k + "_n": (plant[k] if v is None else v)
               for k, v in s["nominal"].items()}
    dv = s["drive"]
    Ts = dv["Ts"] or None
    where = lambda k: _where(path, text, "drive", k)
    if Ts is None:
        for k in ("delay", "encoder_counts", "motor_encoder_counts"):
            if dv[k]:
                raise ValueError(f"{where(k)} = {dv[k]} needs a sample "
                                 "period: set drive.Ts > 0")
        if dv["noise_std"]:
            raise ValueError(f"{where('noise_std')} needs a sample period: "
                             "set drive.Ts > 0")
    if dv["motor_encoder_counts"] and not dv["encoder_counts"]:
        raise ValueError(f"{where('motor_encoder_counts')} needs "
                         "drive.encoder_counts (the load's) too")
    if dv["slew_rate"] != math.inf and dv["tau_torque"] == 0:
        raise ValueError(f"{where('slew_rate')} needs drive.tau_torque > 0 "
                         "(the torque loop the slew limit acts in)")
    try:
        spec = DriveSpec(Ts=Ts, delay=dv["delay"],
                         encoder_counts=dv["encoder_counts"] or None,
                         motor_encoder_counts=dv["motor_encoder_counts"]
                         or None, noise_std=dv["noise_std"],
                         T_max=dv["T_max"], slew_rate=dv["slew_rate"],
                         tau_torque=dv["tau_torque"])
    except ValueError as exc:
        raise ValueError(f"{path}: [drive]: {exc}") from None
    duty = Duty(**{k: v for k, v in s["duty"].items()})
    if len(duty.step_levels) != len(duty.step_times) + 1:
        raise ValueError(
            f"{_where(path, text, 'duty', 'step_levels')}: "
            f"{len(duty.step_levels)} levels for {len(duty.step_times)} "
            "step times: give one more level than times")
    if any(b <= a for a, b in zip(duty.step_times, duty.step_times[1:])) \
            or (duty.step_times and duty.step_times[-1] >= duty.duration):
        raise ValueError(f"{_where(path, text, 'duty', 'step_times')} = "
                         f"{list(duty.step_times)} must increase and end "
                         f"before duty.duration = {duty.duration:g} s")
    req = Requirements(**s["requirements"])
    if req.settling_time >= duty.duration:
        raise ValueError(
            f"{_where(path, text, 'requirements', 'settling_time')} = "
            f"{req.settling_time:g} s must be shorter than duty.duration "
            f"= {duty.duration:g} s")
    df = DriveFile(
        name=s[""]["name"], description=s[""]["description"], plant=plant,
        K_s_range=(lo, hi), friction={"F_c_m": p["F_c_m"],
                                      "F_c_l": p["F_c_l"]},
        backlash=p["backlash"], nominal=nominal, drive=spec,
        requirements=req, duty=duty,
        key=hashlib.sha256(text.encode()).hexdigest(), path=path, text=text)
    try:
        trajectory_reference(duty.step_times, duty.step_levels,
                             **df.trajectory_limits())
    except ValueError as exc:
        raise ValueError(f"{_where(path, text, 'duty', 'step_times')}: "
                         f"{exc}") from None
    return df


#: The drive files shipped in ``twomass_ctrl/drives/``, by name.
SHIPPED_DRIVES = ("paper_reference", "conveyor_1khz")


def shipped_drive(name: str) -> Path:
    """The path of a shipped drive file (:data:`SHIPPED_DRIVES`)."""
    if name not in SHIPPED_DRIVES:
        raise ValueError(f"no shipped drive file {name!r}; shipped: "
                         f"{', '.join(SHIPPED_DRIVES)}")
    return Path(__file__).parent.parent / "drives" / f"{name}.toml"


def load_drive_file(path) -> DriveFile:
    """Read and check a drive file.

    Parameters
    ----------
    path : str or Path
        A TOML file (module notes: sections, fields, units), or the name
        of a shipped one (:data:`SHIPPED_DRIVES`) where no file of that
        name exists.

    Returns
    -------
    DriveFile

    Raises
    ------
    ValueError
        Naming the file, the line and the field, and the allowed range,
        for a missing file, bad TOML, an unknown field, a wrong type or a
        value out of range.

    Examples
    --------
    >>> from twomass_ctrl.run.drivefile import drive_file_text
    >>> d = drive_file_text('name = "x"\\n[drive]\\nTs = 1e-3\\n')
    >>> d.drive.Ts, d.drive.T_max, d.nominal["K_s_n"]
    (0.001, 100.0, 30.0)
    """
    p = Path(path)
    if isinstance(path, str) and path in SHIPPED_DRIVES and not p.exists():
        p = shipped_drive(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"drive file {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"drive file {str(p)!r} cannot be read: "
                         f"{exc}") from None
    return drive_file_text(text, str(p))

