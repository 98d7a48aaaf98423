"""The sampled controller as an FMI 2.0 co-simulation FMU, and back in the loop.

:func:`export_fmu` writes one ``.fmu`` file (a zip) of a loop's sampled
controller, for any FMI 2.0 co-simulation importer (Simulink's FMU Import
block, OpenModelica, fmpy, ...):

* ``modelDescription.xml``: the inputs (``causality="input"``), outputs
  (``"output"``) and parameters (``"parameter"``, ``tunable`` for the
  toolbox's param keys, ``fixed`` for each block's design constants) of
  the C export, under its member names, with the units the toolbox
  declares (:class:`~twomass_ctrl.core.blocks.ParamSpec` units for the parameters,
  :data:`SIGNAL_UNITS` for the signals; a variable whose unit the toolbox
  does not know says so in its ``description``), the sample period as
  ``DefaultExperiment stepSize``, a ``guid`` derived from the hash of the
  sources, and ``generationTool`` with the toolbox version;
* ``binaries/<platform>/<modelIdentifier>.so``: compiled here with the
  system's ``cc`` and the flags of :data:`twomass_ctrl.core.sil.C_FLAGS`
  (plus ``-shared -fPIC``; ``linux64`` on 64-bit Linux, ``darwin64`` and
  a ``.dylib`` on macOS);
* ``sources/``: the :func:`~twomass_ctrl.core.export.export_c` pair (the C is
  not written twice: the FMU calls ``<prefix>_step``), the FMI wrapper
  ``<prefix>_fmi2.c`` and the three FMI 2.0 headers (2-Clause BSD,
  Modelica Association, vendored in ``twomass_ctrl/core/fmi2/``), listed in
  ``<SourceFiles>`` so that any tool can rebuild the binary.

**doStep semantics.** The controller samples at ``t_k = k Ts`` (``k`` an
integer; ``Ts`` the export's period, ``stepSize``). ``fmi2DoStep(tc, h)``
takes, in order, every sample with ``tc <= t_k < tc + h`` (each bound
within ``1e-9 Ts``, the toolbox's
``twomass_ctrl.core.engine.schedule.RATE_TOLERANCE``, so a communication
point that is a sample instant up to rounding counts as that instant),
each one ``<prefix>_step`` on the inputs set before the call. After it
the outputs are those the last sample applies, held (zero-order hold)
until a later sample; before the first sample they are zero, as the
toolbox's held outputs start. A step that contains no sample leaves
everything as it was; one of several ``Ts`` takes several samples on the
same inputs. ``currentCommunicationPoint`` must be where the previous
step ended (or the time of a state restored by ``fmi2SetFMUstate``), so
``canHandleVariableCommunicationStepSize="true"``. A master that steps
the FMU by ``h = Ts`` at the sample instants and applies the outputs it
reads after ``doStep(t_k, Ts)`` over ``[t_k, t_k + Ts)`` runs the drive as
the toolbox simulates it (:func:`fmu_loop` does exactly that); one that
applies them over the next step adds one sample of delay.

The FMU states (``fmi2GetFMUstate``, ``fmi2SetFMUstate``, serialisation)
are copies of the controller's state, parameter, input and output structs
with the time and the mode; errors (a call in the wrong mode, an unknown
value reference, setting an output or, after initialisation, a fixed
parameter, a step that does not start where the last one ended) return
``fmi2Error`` after a message to the logger (category
``logStatusError``).

:func:`fmu_loop` puts the FMU back into the loop in place of the sampled
blocks (as :func:`~twomass_ctrl.core.sil.sil_loop` does with the C), driven
by fmpy's ``FMU2Slave``: the FMU stepped against the toolbox's plant
gives the software-in-the-loop run to the bit. fmpy is needed there only
(``pip install twomass_ctrl[fmu]``); :func:`export_fmu` needs a C
compiler and nothing else.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import math
import re
import shutil
import string
import struct
import subprocess
import sys
import tempfile
import threading
import uuid
import weakref
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from .._version import __version__
from .blocks import output_specs
from .engine.codegen import identifier as _c_name
from .engine.structure import EngineError
from .export import _sampled_set, export_c
from .files import atomic_write, check_file_target
from .sampled import SampledSystem
from .sil import C_FLAGS

__all__ = ["export_fmu", "fmu_loop", "FMUExport", "FMUVariable",
           "SIGNAL_UNITS"]

#: Units of the loop signals a controller reads and writes, by signal
#: name. The toolbox's signals are SI quantities of the two-mass model:
#: angles in rad (the plant's ``theta_l``, ``theta_m`` and everything
#: compared with them: references, errors, the SMC's virtual control
#: ``u_l``), speeds in rad/s (the plant's ``omega_*``, the sliding
#: variables ``s_l``, ``s_m`` of Figs. 4 and 6), torques in N m (the
#: plant's inputs ``T_m``, ``T_L`` and ``T_sp``, and their feedforwards and
#: estimates), the perturbation ``delta_l`` in rad/s^2 (Figs. 8, 13, 15),
#: the SMDs' estimates in the units of the derivatives they estimate.
#: The plant's, the plots' and the figures' docstrings and axis labels
#: give these units; this is the one table of them. A signal missing here
#: (a user's kernel) gets no ``unit`` in the FMU, and its description says
#: that the toolbox does not know it.
SIGNAL_UNITS = {
    # the reference and its derivatives (twomass_ctrl.model.signals)
    "theta_ref": "rad", "theta_ref_dot": "rad/s",
    "theta_ref_ddot": "rad/s^2", "theta_ref_d3": "rad/s^3",
    "theta_ref_d4": "rad/s^4",
    # the plant (twomass_ctrl.model.plant.plant: states, inputs, outputs)
    "theta_l": "rad", "omega_l": "rad/s", "theta_m": "rad",
    "omega_m": "rad/s", "T_m": "N m", "T_L": "N m", "T_sp": "N m",
    "delta_l": "rad/s^2",
    # the SMC, the SMPE and the SMDs
    "u_l": "rad", "s_l": "rad/s", "e_l": "rad", "e_l_dot": "rad/s",
    "s_m": "rad/s", "e_m": "rad", "delta_l_hat": "rad/s^2",
    "u_l_dot_hat": "rad/s", "u_l_ddot_hat": "rad/s^2",
    # the baselines' flatness feedforward, PID, RRC and state feedback
    "theta_m_ff": "rad", "omega_m_ff": "rad/s", "T_sp_ff": "N m",
    "T_m_ff": "N m", "T_ff": "N m", "omega_ref": "rad/s", "T_ref": "N m",
    "T_ref_ff": "N m", "T_sp_hat": "N m", "T_sp_hat_ff": "N m",
    "T_L_hat": "N m", "T_m_raw": "N m", "T_m_excess": "N m",
    # the drive (twomass_ctrl.model.drive.implement: the command before an
    # actuator)
    "T_m_cmd": "N m",
}

# SI base-unit exponents of the symbols the toolbox's unit strings use
_BASE = {"rad": {"rad": 1}, "s": {"s": 1}, "m": {"m": 1}, "kg": {"kg": 1},
         "N": {"kg": 1, "m": 1, "s": -2}, "Hz": {"s": -1}, "1": {}}
_FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h",
                "fmi2TypesPlatform.h")
_FMI_DIR = Path(__file__).resolve().parent / "fmi2"
#: The log category of the FMU's error messages.
LOG_CATEGORY = "logStatusError"


@dataclass(frozen=True)
class FMUVariable:
    """One scalar variable of an exported FMU.

    Attributes
    ----------
    name : str
        Its FMI name: the C member's (an array element ``D[i]`` of the C
        is ``D[i+1]``, FMI's structured names counting from 1).
    value_reference : int
    causality, variability : str
        ``input``/``continuous``, ``output``/``discrete``, or
        ``parameter`` with ``tunable`` or ``fixed``.
    start : float or None
        Its start value (None for an output).
    unit : str or None
        None where the toolbox knows no unit.
    description : str
    member : str
        The C lvalue in the wrapper, e.g. ``in.theta_ref``.
    """

    name: str
    value_reference: int
    causality: str
    variability: str
    start: float | None
    unit: str | None
    description: str
    member: str


@dataclass
class FMUExport:
    """What :func:`export_fmu` wrote.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file.
    model_identifier, model_name, guid : str
    Ts : float
        The sample period (``DefaultExperiment stepSize``).
    platform : str
        The binary's folder, e.g. ``linux64``.
    variables : list of FMUVariable
        In value-reference order: inputs, outputs, parameters.
    sources : list of str
        The files of ``sources/``; the ``.c`` ones are ``<SourceFiles>``.
    """

    path: Path
    model_identifier: str
    model_name: str
    guid: str
    Ts: float
    platform: str
    variables: list
    sources: list

    def names(self, causality: str) -> list:
        """The variable names of one causality, in order."""
        return [v.name for v in self.variables if v.causality == causality]


def _identifier_of(stem: str) -> str:
    name = re.sub(r"\W", "_", stem, flags=re.ASCII) or "controller"
    return name if re.match(r"[A-Za-z_]", name) else "_" + name


def _check_prefix(prefix) -> str:
    if not (isinstance(prefix, str) and re.fullmatch(r"[A-Za-z_]\w*",
                                                       prefix, re.ASCII)):
        raise ValueError(f"prefix = {prefix!r} is not a C identifier "
                         "(letters, digits and _, not starting with a digit)"
                         "; it is the FMU's modelIdentifier")
    if prefix.lower() in {h[:-2].lower() for h in _FMI_HEADERS}:
        raise ValueError(f"prefix = {prefix!r} names an FMI header of the "
                         "FMU's sources; choose another prefix")
    return prefix


def _compiler() -> str:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise EngineError("export_fmu needs a C compiler (cc, gcc or clang "
                          "on PATH) to build the FMU's binary; none was "
                          "found. Nothing was written")
    return cc


def _platform() -> tuple:
    """The FMI 2.0 binaries folder of this machine and the library suffix,
    or ``ValueError``."""
    bits = struct.calcsize("P") * 8
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    raise ValueError(f"export_fmu compiles the FMU's binary with cc on Linux "
                     f"and macOS (FMI 2.0 folders linux64, darwin64); this is "
                     f"{sys.platform!r}: export the C with export_c and build "
                     "an FMU there with your tool chain. Nothing was written")


def _xs_double(v: float) -> str:
    """``v`` as an XML Schema double (``INF``, ``-INF``, ``NaN``)."""
    v = float(v)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "INF" if v > 0 else "-INF"
    return repr(v)


def _unit_note(known: bool, declared_empty: bool = False) -> str:
    if known:
        return ""
    if declared_empty:
        return " [unit: the toolbox declares none (dimensionless, or not " \
            "given)]"
    return " [unit: not known to the toolbox]"


def _signal_unit(name):
    return SIGNAL_UNITS.get(name) or SIGNAL_UNITS.get(name.rstrip("_"))


def _variables(loop, s, sampled, ex) -> list:
    """The FMU's variables of an export: inputs, outputs, parameters.

    Length: one FMI variable per input, output and parameter of the export,
    each with its unit and description.
    """
    leaves = s.leaves
    out = []

    def add(name, causality, variability, start, unit, doc, member):
        out.append(FMUVariable(name, len(out), causality, variability,
                               None if start is None else float(start),
                               unit, doc, member))
    for name, _ in ex.inputs:
        unit = _signal_unit(name)
        add(name, "input", "continuous", 0.0, unit,
            f"the loop's signal {name.rstrip('_')}, read at every sample "
            "t_k = k Ts" + _unit_note(unit is not None), f"in.{name}")
    labels = [(leaves[a].name, lab) for a in sampled
              for lab in leaves[a].output_labels]
    if [n for n, _ in ex.outputs] != [f"{_c_name(b)}_{_c_name(lab)}"
                                      for b, lab in labels]:
        raise EngineError("export_fmu: the export's outputs are not the "
                          "sampled blocks' outputs in order (an export_c "
                          "this version of export_fmu does not know)")
    for (name, _), (block, label) in zip(ex.outputs, labels):
        unit = _signal_unit(label)
        add(name, "output", "discrete", None, unit,
            f"{block}'s output {label}: the value the last sample applies, "
            "held until the next (zero-order hold; zero before the first "
            "sample)" + _unit_note(unit is not None), f"out.{name}")
    # the toolbox's param keys (tunable) and each block's constants (fixed)
    run_keys = {}
    for a in sampled:
        leaf = leaves[a]
        for key in {**leaf.params, **getattr(leaf, "param_specs", {})}:
            run_keys.setdefault(_c_name(key), (key, leaf))
    for key in dict(loop.params):
        run_keys.setdefault(_c_name(key), (key, None))
    owners = [(_c_name(leaves[a].name) + "_", leaves[a]) for a in sampled]
    values = iter(ex.param_values.tolist())
    for name, size in ex.params:
        if name in run_keys:
            key, leaf = run_keys[name]
            spec = getattr(leaf, "param_specs", {}).get(key) if leaf else None
            unit = spec.unit if spec is not None and spec.unit else None
            doc = (spec.describe() if spec is not None else
                   f"the toolbox's parameter {key}")
            add(name, "parameter", "tunable", next(values), unit,
                f"{doc}; toolbox key {key}, read at every sample (tunable "
                "between steps)" + _unit_note(unit is not None,
                                              spec is not None),
                f"p.{name}")
            continue
        block, const, kernel = "", name, None
        for pre, leaf in owners:
            if name.startswith(pre):
                block, const = leaf.name, name[len(pre):]
                kernel = leaf.kernel
                break
        unit = "s" if const == "Ts" else None
        if const == "Ts":
            what = (f"{block}'s sample period as its discretisation reads "
                    "it (the FMU samples at stepSize whatever it holds)")
        elif kernel is not None and const not in {
                _c_name(n) for n in kernel.constants}:
            what = (f"{block}'s argument {const}, derived in Python from "
                    f"{', '.join(kernel.param_names)} when exported")
        else:
            what = f"{block}: fixed by the design ({const})"
        for i in range(1 if size is None else size):
            fmi = name if size is None else f"{name}[{i + 1}]"
            c = name if size is None else f"{name}[{i}]"
            add(fmi, "parameter", "fixed", next(values), unit,
                f"{what}; C member {c}, set only before "
                "fmi2ExitInitializationMode" + _unit_note(unit is not None),
                f"p.{c}")
    return out


def _parse_unit(text: str):
    """SI base exponents of a unit string such as ``N m/(rad s)``, or None
    where a symbol is not one of :data:`_BASE`."""
    tokens = re.findall(r"[A-Za-z]+|\d+|[()/^]", text)
    if "".join(tokens) != re.sub(r"\s", "", text):
        return None
    pos = [0]

    def peek():
        return tokens[pos[0]] if pos[0] < len(tokens) else None

    def take():
        pos[0] += 1
        return tokens[pos[0] - 1]

    def atom():
        t = take()
        if t == "(":
            e = product()
            if take() != ")":
                raise ValueError(text)
        elif t in _BASE:
            e = dict(_BASE[t])
        else:
            raise ValueError(text)
        if peek() == "^":
            take()
            n = int(take())
            e = {k: v * n for k, v in e.items()}
        return e

    def product():
        e = atom()
        while peek() not in (None, ")"):
            if peek() == "/":
                take()
                for k, v in atom().items():
                    e[k] = e.get(k, 0) - v
            else:
                for k, v in atom().items():
                    e[k] = e.get(k, 0) + v
        return {k: v for k, v in e.items() if v}
    try:
        e = product()
    except (ValueError, IndexError):
        return None
    return e if pos[0] == len(tokens) else None


def _semantics(Ts: float) -> str:
    return (f"Sampled at t_k = k Ts, Ts = {Ts!r} s. fmi2DoStep(tc, h) takes "
            "every sample with tc <= t_k < tc + h (within 1e-9 Ts), in order, "
            "each on the inputs set before the call; the outputs are then "
            "those the last sample applies, held (zero-order hold) until a "
            "later sample; zero before the first.")


def _model_description(md_name, identifier, Ts, variables, c_files,
                       guid) -> str:
    """The model description XML of an export.

    Length: the XML document element by element, in the order FMI 2.0 gives it.
    """
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": md_name, "guid": guid,
        "description": f"{md_name}: a sampled controller exported by "
        f"twomass_ctrl {__version__}. " + _semantics(Ts),
        "generationTool": f"twomass_ctrl {__version__}",
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0"})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false"})
    files = ET.SubElement(cs, "SourceFiles")
    for name in c_files:
        ET.SubElement(files, "File", {"name": name})
    units = sorted({v.unit for v in variables if v.unit})
    if units:
        defs = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            u = ET.SubElement(defs, "Unit", {"name": unit})
            base = _parse_unit(unit)
            if base:
                ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in
                                              sorted(base.items())})
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", {
        "name": LOG_CATEGORY, "description": "the reason of every call "
        "that returns fmi2Error (always sent to the logger)"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0",
                                              "stepSize": repr(float(Ts))})
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(v.value_reference),
                 "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if v.causality == "output":
            attrs["initial"] = "calculated"
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        real = {}
        if v.start is not None:
            real["start"] = _xs_double(v.start)
        if v.unit:
            real["unit"] = v.unit
        ET.SubElement(sv, "Real", real)
    ms = ET.SubElement(root, "ModelStructure")
    outs = [str(v.value_reference + 1) for v in variables
            if v.causality == "output"]
    # no direct feedthrough: the outputs after a step are those of its
    # samples; inputs set afterwards reach them at the next step only
    for tag in ("Outputs", "InitialUnknowns"):
        el = ET.SubElement(ms, tag)
        for index in outs:
            ET.SubElement(el, "Unknown", {"index": index,
                                          "dependencies": ""})
    ET.indent(root, "  ")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            + ET.tostring(root, encoding="unicode") + "\n")


_WRAPPER = string.Template(r"""/* ${P}_fmi2.c: the FMI 2.0 co-simulation interface of
   ${P}_step (${P}.c), written by twomass_ctrl ${VERSION}
   (twomass_ctrl.core.fmu.export_fmu); do not edit.

   The controller samples at t_k = k Ts, Ts = ${TS} s, k an integer.
   fmi2DoStep(tc, h) takes, in order, every sample with tc <= t_k < tc + h
   (each bound within 1e-9 Ts), each one ${P}_step on the inputs set before
   the call; the outputs are then those the last sample applies, held
   (zero-order hold) until a later sample takes over; zero before the
   first sample. A step must start where the previous one ended (or at the
   time of a state restored by fmi2SetFMUstate). No globals: any number of
   instances. */

#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "${P}.h"

#define FMU_GUID "${GUID}"
#define FMU_NVARS ${NVARS}
#define FMU_TS ${PU}_TS
#define FMU_HEADER (sizeof FMU_GUID - 1)

enum { FMU_INPUT, FMU_OUTPUT, FMU_TUNABLE, FMU_FIXED };

/* every variable, by value reference */
static const char *const fmu_name[FMU_NVARS] = {
${NAMES}
};
static const unsigned char fmu_kind[FMU_NVARS] = {
${KINDS}
};

typedef enum {
    INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED, FAILED
} Phase;
static const char *const phase_name[] = {
    "instantiated", "initialization mode", "stepping", "terminated",
    "error (call fmi2Reset, fmi2SetFMUstate or fmi2FreeInstance)"};

/* everything an FMU state holds (fmi2GetFMUstate copies it) */
typedef struct {
    ${P}_state s;     /* s.k: the index k of the next sample t_k = k Ts */
    ${P}_params p;
    ${P}_inputs in;
    ${P}_outputs out;
    fmi2Real time;    /* the communication point reached */
    long phase;       /* a Phase */
} Model;

typedef struct {
    Model m;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    char *name;
    fmi2Boolean logging;
    fmi2Real *var[FMU_NVARS];
} Component;

#define FMU_SERIAL (FMU_HEADER + sizeof(Model))
#define IN_PHASE(c, mask) ((((unsigned)(mask)) >> (c)->m.phase) & 1u)
#define P_INSTANTIATED (1u << INSTANTIATED)
#define P_INITIALIZATION (1u << INITIALIZATION)
#define P_STEPPING (1u << STEPPING)

static void send(fmi2CallbackLogger logger, fmi2ComponentEnvironment env,
                 fmi2String name, const char *fmt, va_list ap)
{
    char msg[640];
    size_t i;
    if (!logger) return;
    vsnprintf(msg, sizeof msg, fmt, ap);
    for (i = 0; msg[i]; i++)
        if (msg[i] == '%') msg[i] = '?';  /* the logger reads a format */
    logger(env, name ? name : "?", fmi2Error, "${LOG}", msg);
}

/* log the reason, enter the error phase */
static fmi2Status fail(Component *c, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    send(c->logger, c->env, c->name, fmt, ap);
    va_end(ap);
    c->m.phase = FAILED;
    return fmi2Error;
}

static void refuse(const fmi2CallbackFunctions *f, fmi2String name,
                   const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    send(f->logger, f->componentEnvironment, name, fmt, ap);
    va_end(ap);
}

static fmi2Status wrong_phase(Component *c, const char *fn)
{
    return fail(c, "%s is not allowed in phase '%s'", fn,
                phase_name[c->m.phase]);
}

static fmi2Real slack(fmi2Real t)
{
    return 1e-9 * FMU_TS + 8.0 * DBL_EPSILON * fabs(t);
}

static void bind(Component *c)
{
${BIND}
}

static void reset_model(Component *c)
{
    memset(&c->m, 0, sizeof c->m);
    ${P}_params_default(&c->m.p);
    ${P}_init(&c->m.s, &c->m.p);
    c->m.time = 0.0;
    c->m.phase = INSTANTIATED;
}

/* ---- inquiry, logging, instances */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn,
                               size_t nCategories,
                               const fmi2String categories[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c) return fmi2Error;
    for (i = 0; i < nCategories; i++)
        if (!categories || !categories[i] ||
            strcmp(categories[i], "${LOG}") != 0)
            return fail(c, "fmi2SetDebugLogging: unknown log category '%s' "
                        "(this FMU has ${LOG})",
                        categories && categories[i] ? categories[i] : "");
    c->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                              fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Component *c;
    size_t n;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;
    if (!functions->allocateMemory || !functions->freeMemory) {
        refuse(functions, instanceName, "fmi2Instantiate: the callbacks "
               "allocateMemory and freeMemory are required");
        return NULL;
    }
    if (!instanceName || !instanceName[0]) {
        refuse(functions, instanceName, "fmi2Instantiate: the instanceName "
               "is empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        refuse(functions, instanceName, "fmi2Instantiate: ${P} is a "
               "co-simulation FMU (fmi2CoSimulation), not model exchange");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FMU_GUID) != 0) {
        refuse(functions, instanceName, "fmi2Instantiate: GUID %s is not "
               "this binary's %s (modelDescription.xml and binary of "
               "different exports)", fmuGUID ? fmuGUID : "(none)", FMU_GUID);
        return NULL;
    }
    c = (Component *)functions->allocateMemory(1, sizeof(Component));
    if (!c) {
        refuse(functions, instanceName, "fmi2Instantiate: out of memory");
        return NULL;
    }
    n = strlen(instanceName) + 1;
    c->name = (char *)functions->allocateMemory(n, 1);
    if (!c->name) {
        functions->freeMemory(c);
        refuse(functions, instanceName, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(c->name, instanceName, n);
    c->logger = functions->logger;
    c->allocate = functions->allocateMemory;
    c->release = functions->freeMemory;
    c->env = functions->componentEnvironment;
    c->logging = loggingOn;
    bind(c);
    reset_model(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (!c) return;
    c->release(c->name);
    c->release(c);
}

/* ---- initialisation, termination, reset */
fmi2Status fmi2SetupExperiment(fmi2Component comp,
                               fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    Component *c = (Component *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!c) return fmi2Error;
    if (!IN_PHASE(c, P_INSTANTIATED))
        return wrong_phase(c, "fmi2SetupExperiment");
    if (!isfinite(startTime) || fabs(startTime / FMU_TS) > LONG_MAX / 4.0)
        return fail(c, "fmi2SetupExperiment: startTime = %g is not a finite "
                    "time this FMU can count samples to (Ts = %g s)",
                    startTime, FMU_TS);
    c->m.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    if (!IN_PHASE(c, P_INSTANTIATED))
        return wrong_phase(c, "fmi2EnterInitializationMode");
    c->m.phase = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Component *c = (Component *)comp;
    long k;
    fmi2Real lo;
    if (!c) return fmi2Error;
    if (!IN_PHASE(c, P_INITIALIZATION))
        return wrong_phase(c, "fmi2ExitInitializationMode");
    /* the first sample: the least k with k Ts >= startTime (within slack) */
    lo = c->m.time - slack(c->m.time);
    k = (long)ceil(lo / FMU_TS);
    while ((fmi2Real)k * FMU_TS < lo) k++;
    while ((fmi2Real)(k - 1) * FMU_TS >= lo) k--;
    ${P}_init(&c->m.s, &c->m.p);
    c->m.s.k = k;
    c->m.phase = STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    if (!IN_PHASE(c, P_STEPPING)) return wrong_phase(c, "fmi2Terminate");
    c->m.phase = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    reset_model(c);
    return fmi2OK;
}

/* ---- values */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[],
                       size_t nvr, fmi2Real value[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value))
        return fail(c, "fmi2GetReal: vr or value is NULL");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= FMU_NVARS)
            return fail(c, "fmi2GetReal: value reference %u is no variable "
                        "of this FMU (0 to %d)", vr[i], FMU_NVARS - 1);
        value[i] = *c->var[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[],
                       size_t nvr, const fmi2Real value[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c) return fmi2Error;
    if (!IN_PHASE(c, P_INSTANTIATED | P_INITIALIZATION | P_STEPPING))
        return wrong_phase(c, "fmi2SetReal");
    if (nvr && (!vr || !value))
        return fail(c, "fmi2SetReal: vr or value is NULL");
    for (i = 0; i < nvr; i++) {  /* all or nothing */
        if (vr[i] >= FMU_NVARS)
            return fail(c, "fmi2SetReal: value reference %u is no variable "
                        "of this FMU (0 to %d)", vr[i], FMU_NVARS - 1);
        if (fmu_kind[vr[i]] == FMU_OUTPUT)
            return fail(c, "fmi2SetReal: %s (value reference %u) is an "
                        "output: the FMU computes it", fmu_name[vr[i]],
                        vr[i]);
        if (fmu_kind[vr[i]] == FMU_FIXED && c->m.phase == STEPPING)
            return fail(c, "fmi2SetReal: %s (value reference %u) is a fixed "
                        "parameter: set it before fmi2ExitInitializationMode",
                        fmu_name[vr[i]], vr[i]);
    }
    for (i = 0; i < nvr; i++) *c->var[vr[i]] = value[i];
    return fmi2OK;
}

static fmi2Status none_of(Component *c, const char *fn, const char *type,
                          size_t nvr, const fmi2ValueReference vr[])
{
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "%s: this FMU has no %s variables (value reference %u)",
                fn, type, vr ? vr[0] : 0u);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[],
                          size_t nvr, fmi2Integer value[])
{
    (void)value;
    return none_of((Component *)comp, "fmi2GetInteger", "Integer", nvr, vr);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[],
                          size_t nvr, fmi2Boolean value[])
{
    (void)value;
    return none_of((Component *)comp, "fmi2GetBoolean", "Boolean", nvr, vr);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[],
                         size_t nvr, fmi2String value[])
{
    (void)value;
    return none_of((Component *)comp, "fmi2GetString", "String", nvr, vr);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[],
                          size_t nvr, const fmi2Integer value[])
{
    (void)value;
    return none_of((Component *)comp, "fmi2SetInteger", "Integer", nvr, vr);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[],
                          size_t nvr, const fmi2Boolean value[])
{
    (void)value;
    return none_of((Component *)comp, "fmi2SetBoolean", "Boolean", nvr, vr);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[],
                         size_t nvr, const fmi2String value[])
{
    (void)value;
    return none_of((Component *)comp, "fmi2SetString", "String", nvr, vr);
}

/* ---- FMU states: copies of the Model */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    Component *c = (Component *)comp;
    Model *copy;
    if (!c) return fmi2Error;
    if (!FMUstate) return fail(c, "fmi2GetFMUstate: FMUstate is NULL");
    copy = (Model *)*FMUstate;
    if (!copy) {
        copy = (Model *)c->allocate(1, sizeof(Model));
        if (!copy) return fail(c, "fmi2GetFMUstate: out of memory");
    }
    memcpy(copy, &c->m, sizeof(Model));
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate) return fail(c, "fmi2SetFMUstate: FMUstate is NULL");
    memcpy(&c->m, FMUstate, sizeof(Model));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    if (FMUstate && *FMUstate) {
        c->release(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp,
                                      fmi2FMUstate FMUstate, size_t *size)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate || !size)
        return fail(c, "fmi2SerializedFMUstateSize: FMUstate or size is "
                    "NULL");
    *size = FMU_SERIAL;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate || !serializedState)
        return fail(c, "fmi2SerializeFMUstate: FMUstate or serializedState "
                    "is NULL");
    if (size != FMU_SERIAL)
        return fail(c, "fmi2SerializeFMUstate: size %lu, but a state takes "
                    "%lu bytes (fmi2SerializedFMUstateSize)",
                    (unsigned long)size, (unsigned long)FMU_SERIAL);
    memcpy(serializedState, FMU_GUID, FMU_HEADER);
    memcpy(serializedState + FMU_HEADER, FMUstate, sizeof(Model));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp,
                                   const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    Component *c = (Component *)comp;
    Model m;
    if (!c) return fmi2Error;
    if (!serializedState || !FMUstate)
        return fail(c, "fmi2DeSerializeFMUstate: serializedState or "
                    "FMUstate is NULL");
    if (size != FMU_SERIAL ||
        memcmp(serializedState, FMU_GUID, FMU_HEADER) != 0)
        return fail(c, "fmi2DeSerializeFMUstate: %lu bytes that are not a "
                    "state of this FMU (%lu bytes starting with its GUID)",
                    (unsigned long)size, (unsigned long)FMU_SERIAL);
    memcpy(&m, serializedState + FMU_HEADER, sizeof m);
    if (m.phase < INSTANTIATED || m.phase > FAILED)
        return fail(c, "fmi2DeSerializeFMUstate: a corrupt state");
    if (!*FMUstate) {
        *FMUstate = c->allocate(1, sizeof(Model));
        if (!*FMUstate)
            return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(*FMUstate, &m, sizeof m);
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(
    fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
    size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
    const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    Component *c = (Component *)comp;
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    if (!c) return fmi2Error;
    return fail(c, "fmi2GetDirectionalDerivative: not provided "
                "(providesDirectionalDerivative=false)");
}

/* ---- co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp,
                                       const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    Component *c = (Component *)comp;
    (void)vr;
    (void)order;
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "fmi2SetRealInputDerivatives: the FMU does not "
                "interpolate its inputs (canInterpolateInputs=false): it "
                "reads them at the samples");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp,
                                        const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    Component *c = (Component *)comp;
    (void)vr;
    (void)order;
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "fmi2GetRealOutputDerivatives: the outputs are held "
                "(maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Component *c = (Component *)comp;
    fmi2Real tc = currentCommunicationPoint, h = communicationStepSize;
    fmi2Real end, hi;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    if (!IN_PHASE(c, P_STEPPING)) return wrong_phase(c, "fmi2DoStep");
    if (!isfinite(tc) || !isfinite(h) || !(h > 0.0))
        return fail(c, "fmi2DoStep: communicationStepSize = %g must be "
                    "finite and > 0 (currentCommunicationPoint = %g)", h, tc);
    if (fabs(tc - c->m.time) > slack(tc))
        return fail(c, "fmi2DoStep: currentCommunicationPoint = %.17g, but "
                    "the FMU is at t = %.17g: a step starts where the "
                    "previous one ended (or at a state restored by "
                    "fmi2SetFMUstate)", tc, c->m.time);
    end = tc + h;
    if (fabs(end / FMU_TS) > LONG_MAX / 4.0)
        return fail(c, "fmi2DoStep: t = %g is too far from 0 to count "
                    "samples of Ts = %g s", end, FMU_TS);
    /* the samples t_k = k Ts with tc <= t_k < tc + h, on these inputs */
    hi = end - slack(end);
    while ((fmi2Real)c->m.s.k * FMU_TS < hi)
        ${P}_step(&c->m.s, &c->m.p, &c->m.in, &c->m.out);
    c->m.time = end;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    return fail(c, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending "
                "(canRunAsynchronuously=false)");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s,
                         fmi2Status *value)
{
    (void)s;
    (void)value;
    return comp ? fmi2Discard : fmi2Error;  /* nothing is ever pending */
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s,
                             fmi2Real *value)
{
    Component *c = (Component *)comp;
    if (!c) return fmi2Error;
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = c->m.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s,
                                fmi2Integer *value)
{
    (void)s;
    (void)value;
    return comp ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s,
                                fmi2Boolean *value)
{
    if (!comp) return fmi2Error;
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False;  /* the FMU never asks to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s,
                               fmi2String *value)
{
    (void)s;
    (void)value;
    return comp ? fmi2Discard : fmi2Error;
}
""")


def _wrapper(prefix, Ts, guid, variables) -> str:
    kinds = {"input": "FMU_INPUT", "output": "FMU_OUTPUT",
             "tunable": "FMU_TUNABLE", "fixed": "FMU_FIXED"}

    def kind(v):
        return kinds[v.causality if v.causality != "parameter"
                     else v.variability]
    return _WRAPPER.substitute(
        P=prefix, PU=prefix.upper(), VERSION=__version__, TS=repr(Ts),
        GUID=guid, LOG=LOG_CATEGORY, NVARS=len(variables),
        NAMES="\n".join(f'    "{v.name}",' for v in variables),
        KINDS="\n".join(f"    {kind(v)},  /* {v.name} */" for v in variables),
        BIND="\n".join(f"    c->var[{v.value_reference}] = &c->m.{v.member};"
                       for v in variables))


def _zip(members) -> bytes:
    """The FMU archive, byte for byte the same for the same members (fixed
    times, sorted order as given)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data, mode in members:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, data)
    return buf.getvalue()


def _check_fmu_path(path) -> Path:
    path = Path(path)
    try:
        check_file_target(path, "export_fmu path")
    except ValueError as err:
        raise ValueError(f"{err}. Nothing was written") from None
    return path


def export_fmu(controller, Ts=None, path="controller.fmu", *, prefix=None,
               model_name=None) -> FMUExport:
    """Write the sampled controller of a loop as an FMI 2.0 co-simulation
    FMU.

    Parameters
    ----------
    controller : IO system
        A loop whose sampled blocks are the controller, as
        :func:`~twomass_ctrl.core.export.export_c` takes it.
    Ts : float, optional
        Sample period (s), checked against the loop's.
    path : path, optional
        The ``.fmu`` file, written whole or not at all
        (:func:`twomass_ctrl.core.files.atomic_write`: an existing file is
        replaced only by a complete FMU; a folder, FIFO, device or a file
        with other hard links is refused, as is a missing or unwritable
        folder).
    prefix : str, optional
        The C prefix and the FMU's ``modelIdentifier`` (a C identifier;
        default: the file name's stem, other characters replaced by
        ``_``).
    model_name : str, optional
        ``modelName`` (default: the loop's name).

    Returns
    -------
    FMUExport

    Raises
    ------
    ValueError
        Naming the culprit: a continuous controller or a loop without
        sampled blocks, a prefix that is not a C identifier, a path that
        cannot take the file, no C compiler (then nothing is written; an
        existing file at ``path`` is left as it was).

    Notes
    -----
    The module notes (:mod:`twomass_ctrl.core.fmu`) give the contents and the
    ``fmi2DoStep`` semantics. The C is :func:`~twomass_ctrl.core.export.export_c`'s
    (double); the wrapper compiles with the export's flags, warning free
    under ``-Wall -Wextra -Werror -pedantic``.
    """
    path = Path(path)
    prefix = _check_prefix(_identifier_of(path.stem) if prefix is None
                           else prefix)
    _check_fmu_path(path)
    plat, suffix = _platform()
    cc = _compiler()
    loop = controller
    s, sampled, period = _sampled_set(loop)
    name = model_name if model_name is not None else loop.name
    if not (isinstance(name, str) and name.strip()):
        raise ValueError(f"model_name = {model_name!r} must be a non-empty "
                         "string")
    with tempfile.TemporaryDirectory(prefix="twomass_ctrl-fmu-") as tmp:
        src = Path(tmp) / "sources"
        ex = export_c(loop, Ts, src, prefix=prefix)
        variables = _variables(loop, s, sampled, ex)
        c_files = [ex.source.name, f"{prefix}_fmi2.c"]
        placeholder = "{00000000-0000-0000-0000-000000000000}"
        md = _model_description(name, prefix, period, variables, c_files,
                                placeholder)
        wrapper = _wrapper(prefix, period, placeholder, variables)
        headers = {h: (_FMI_DIR / h).read_bytes() for h in _FMI_HEADERS}
        digest = hashlib.sha256()
        for part in (md.encode(), wrapper.encode(), ex.header.read_bytes(),
                     ex.source.read_bytes(), *headers.values()):
            digest.update(hashlib.sha256(part).digest())
        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL,
                                    "twomass_ctrl-fmu:" + digest.hexdigest()
                                    )) + "}"
        md = md.replace(placeholder, guid)
        wrapper = wrapper.replace(placeholder, guid)
        (src / c_files[1]).write_text(wrapper)
        for h, data in headers.items():
            (src / h).write_bytes(data)
        lib = Path(tmp) / f"{prefix}{suffix}"
        # only the fmi2* entry points (FMI2_Export: default visibility)
        # leave the library: two FMUs of one prefix loaded into one host
        # never call each other's <prefix>_step
        res = subprocess.run([cc, *C_FLAGS, "-shared", "-fPIC",
                              "-fvisibility=hidden", "-I",
                              str(src), *(str(src / f) for f in c_files),
                              "-o", str(lib), "-lm"],
                             capture_output=True, text=True)
        if res.returncode:
            raise EngineError(f"{cc} refused the FMU's sources "
                              f"({', '.join(c_files)}):\n"
                              f"{res.stderr[-2000:]}\nNothing was written")
        sources = [ex.header.name, *c_files, *_FMI_HEADERS]
        data = _zip([("modelDescription.xml", md.encode(), 0o644),
                     (f"binaries/{plat}/{prefix}{suffix}", lib.read_bytes(),
                      0o755),
                     *((f"sources/{f}", (src / f).read_bytes(), 0o644)
                       for f in sources)])
    atomic_write(path, data, "export_fmu path")
    return FMUExport(path=path, model_identifier=prefix, model_name=name,
                     guid=guid, Ts=period, platform=plat,
                     variables=variables, sources=sources)


# ------------------------------------------------------------- in the loop
def _fmpy():
    try:
        import fmpy
        import fmpy.fmi2
    except ImportError:
        raise ImportError("fmu_loop runs the FMU with fmpy, which is not "
                          "installed: pip install fmpy (or "
                          "twomass_ctrl[fmu])") from None
    return fmpy


class _FMUBlock(SampledSystem):
    """The FMU as a sampled block; it holds an FMU instance loaded in this
    process, so pickling it is refused (run such loops on threads)."""

    def __reduce__(self):
        raise TypeError("an FMU-in-the-loop block holds an FMU instance "
                        "loaded in this process; run it here (threads), not "
                        "in worker processes")


class _Controller:
    """One FMU instance behind a pure function ``(t, xd, u) -> (xd', y)``.

    The block's discrete state is the FMU's serialised state
    (``fmi2SerializeFMUstate``), three bytes to a float (each a whole
    number below 2^24), after a first entry 1.0 (0.0: not started, the
    FMU as initialised at the sample's time). Each sample restores that
    state, sets the inputs, ``doStep(t_k, Ts)`` and reads the outputs and
    the new state, so runs, repeated runs and threads (one at a time,
    under a lock) never share an FMU's history.
    """

    def __init__(self, fmpy, md, unzipdir, Ts, in_vrs, out_vrs, parameters):
        from fmpy.fmi2 import FMU2Slave, fmi2FMUstate
        self.Ts = float(Ts)
        self.in_vrs, self.out_vrs = list(in_vrs), list(out_vrs)
        self.parameters = parameters
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="fmu_controller")
        self.fmu.instantiate()
        self.lock = threading.Lock()
        self.handle = fmi2FMUstate()
        self._memo = None
        self._initialize(0.0)
        self._get_state()
        self.nbytes = len(self.fmu.serializeFMUstate(self.handle))
        self.nwords = -(-self.nbytes // 3)

    def _initialize(self, t):
        fmu = self.fmu
        fmu.reset()
        fmu.setupExperiment(startTime=float(t))
        fmu.enterInitializationMode()
        if self.parameters:
            vrs, values = zip(*self.parameters)
            fmu.setReal(list(vrs), list(values))
        fmu.exitInitializationMode()

    def _get_state(self):
        from ctypes import byref
        self.fmu.fmi2GetFMUstate(self.fmu.component, byref(self.handle))

    def _encode(self, raw: bytes) -> np.ndarray:
        b = np.frombuffer(raw + bytes(3 * self.nwords - len(raw)),
                          dtype=np.uint8).reshape(-1, 3).astype(np.int64)
        words = (b[:, 0] << 16) | (b[:, 1] << 8) | b[:, 2]
        return np.concatenate(([1.0], words.astype(float)))

    def _decode(self, xd) -> bytes:
        w = np.asarray(xd[1:], dtype=float)
        if w.size != self.nwords or np.any(w != np.round(w)) or \
                np.any((w < 0) | (w >= 1 << 24)):
            raise ValueError("the FMU block's state is not a state it wrote "
                             "(set no x0 for its states)")
        w = w.astype(np.int64)
        b = np.stack([w >> 16, (w >> 8) & 255, w & 255], axis=1)
        return b.astype(np.uint8).tobytes()[:self.nbytes]

    def __call__(self, t, xd, u):
        xd = np.asarray(xd, dtype=float)
        u = np.asarray(u, dtype=float).ravel()
        key = (float(t), xd.tobytes(), u.tobytes())
        with self.lock:
            if self._memo is None or self._memo[0] != key:
                if xd[0] == 0.0:
                    self._initialize(t)
                else:
                    self.fmu.deSerializeFMUstate(self._decode(xd),
                                                 self.handle)
                    self.fmu.setFMUstate(self.handle)
                self.fmu.setReal(self.in_vrs, u.tolist())
                self.fmu.doStep(float(t), self.Ts)
                y = np.array(self.fmu.getReal(self.out_vrs), dtype=float)
                self._get_state()
                x = self._encode(self.fmu.serializeFMUstate(self.handle))
                self._memo = (key, (x, y))
            x, y = self._memo[1]
        return x.copy(), y.copy()

    def close(self):
        with contextlib.suppress(Exception):
            from ctypes import byref
            self.fmu.fmi2FreeFMUstate(self.fmu.component, byref(self.handle))
            self.fmu.freeInstance()


def _release(controller, folder):
    controller.close()
    shutil.rmtree(folder, ignore_errors=True)


def _fmu_description(fmpy, fmu_path, loop, period):
    """The model description of the FMU that is to replace ``loop``'s
    sampled blocks (sampled at ``period``), refused unless it is FMI 2.0
    co-simulation, can save its state and samples at ``period``."""
    if not fmu_path.is_file():
        raise ValueError(f"fmu_path = {str(fmu_path)!r} is not a file")
    try:
        md = fmpy.read_model_description(str(fmu_path))
    except Exception as err:
        raise ValueError(f"{fmu_path} is not a readable FMU: {err}") \
            from None
    cs = md.coSimulation
    if md.fmiVersion != "2.0" or cs is None:
        raise ValueError(f"{fmu_path}: fmu_loop takes an FMI 2.0 "
                         "co-simulation FMU (this one: FMI "
                         f"{md.fmiVersion}, co-simulation "
                         f"{'yes' if cs else 'no'})")
    if not (cs.canGetAndSetFMUstate and cs.canSerializeFMUstate):
        raise ValueError(f"{fmu_path}: fmu_loop keeps the FMU's state in the "
                         "loop, so the FMU must get, set and serialise its "
                         "state (canGetAndSetFMUstate, canSerializeFMUstate)")
    step = md.defaultExperiment.stepSize if md.defaultExperiment else None
    if step is not None and not np.isclose(float(step), period, rtol=1e-9,
                                           atol=0):
        raise ValueError(f"{fmu_path} samples at stepSize = {step} s, the "
                         f"loop {loop.name!r} at Ts = {period:g} s")
    return md


def fmu_loop(loop, fmu_path, name=None, parameters=None):
    """The loop with its sampled controller replaced by an FMU.

    Length: each of the FMU's variables matched to the loop's signals, every
    mismatch refused with its own message.

    The FMU (one of :func:`export_fmu` for this loop, or any FMI 2.0
    co-simulation FMU with the same variable names that can serialise its
    state) runs through fmpy's ``FMU2Slave`` as one
    :class:`~twomass_ctrl.core.sampled.SampledSystem`: at every sample
    ``t_k`` its inputs are set from the loop, ``doStep(t_k, Ts)`` takes the
    sample, and the outputs it then holds are applied until the next one,
    as the sampled blocks it replaces would apply theirs. The python engine
    runs it.

    Parameters
    ----------
    loop : IO system
        A loop with sampled blocks (as :func:`export_fmu` takes).
    fmu_path : path
        The ``.fmu`` file.
    name : str, optional
        Name of the new loop (default ``'<loop>_fmu'``).
    parameters : dict, optional
        Values of the FMU's parameters, by name, set at every start.

    Returns
    -------
    control.InterconnectedSystem
        Same inputs and outputs as ``loop``.

    Raises
    ------
    ImportError
        Without fmpy.
    ValueError
        If the FMU is not a co-simulation FMU for this loop (its sample
        period, its outputs, inputs the loop does not have), or cannot
        serialise its state.
    """
    fmpy = _fmpy()
    s, sampled, period = _sampled_set(loop)
    fmu_path = Path(fmu_path)
    md = _fmu_description(fmpy, fmu_path, loop, period)
    by_name = {v.name: v for v in md.modelVariables}
    leaves = s.leaves
    members = [(f"{_c_name(leaves[a].name)}_{_c_name(lab)}", lab)
               for a in sampled for lab in leaves[a].output_labels]
    missing = [m for m, _ in members if m not in by_name
               or by_name[m].causality != "output"]
    if missing:
        raise ValueError(f"{fmu_path} lacks the outputs {missing} of the "
                         f"sampled blocks of {loop.name!r}")
    labels = [lab for _, lab in members]
    outs = [lab if labels.count(lab) == 1 else m for m, lab in members]
    S = set(sampled)
    signals = set(loop.input_labels) | {
        lab for a, leaf in enumerate(leaves) if a not in S
        for lab in leaf.output_labels}
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    unknown = [v.name for v in inputs if v.name not in signals]
    if unknown:
        raise ValueError(f"{fmu_path}'s inputs {unknown} are no signals of "
                         f"{loop.name!r} (its inputs and the outputs of its "
                         "other blocks)")
    sets = []
    for key, value in (parameters or {}).items():
        v = by_name.get(key)
        if v is None or v.causality != "parameter":
            raise ValueError(f"parameters: {key!r} is no parameter of "
                             f"{fmu_path}")
        sets.append((v.valueReference, float(value)))
    folder = fmpy.extract(str(fmu_path))
    try:
        ctl = _Controller(fmpy, md, folder, period,
                          [v.valueReference for v in inputs],
                          [by_name[m].valueReference for m, _ in members],
                          sets)
    except Exception:
        shutil.rmtree(folder, ignore_errors=True)
        raise

    def update(t, xd, u, params):
        return ctl(t, xd, u)[0]

    def output(t, xd, u, params):
        return ctl(t, xd, u)[1]
    block = _FMUBlock(None, period, python=(update, output),
                      rule="discrete", inputs=[v.name for v in inputs],
                      outputs=outs, params={}, param_specs={},
                      states=["fmu_started"] + [f"fmu_state{i}" for i in
                                                range(ctl.nwords)],
                      name="fmu_controller",
                      rule_doc=f"the FMU {fmu_path.name} (fmpy FMU2Slave, "
                      "doStep(t_k, Ts) at every sample; python engine)")
    block.fmu_controller = ctl
    weakref.finalize(block, _release, ctl, folder)
    blocks = [leaf for a, leaf in enumerate(leaves) if a not in S] + [block]
    return ct.interconnect(blocks, inplist=loop.input_labels,
                           inputs=loop.input_labels,
                           outlist=output_specs(blocks, loop.output_labels),
                           outputs=loop.output_labels, check_unused=False,
                           name=name or f"{loop.name}_fmu")

