"""Generated C for one model: ``model.c`` (CasADi CodeGenerator) and ``config.h`` (sizes, GUID, tables).

The value-reference layout written here is the one ``fmu/model.h`` documents: Modelica parameters,
the glue's ``rtol``/``atol``, states, derivatives, inputs, algebraic outputs; then the Integer
parameters ``solver`` and ``n_substeps``.

``model.c`` is not compiled on its own: ``fmi2Functions.c`` includes it, and every function and
table in it is made ``static``, so that the binary exports the fmi2 functions only and the sources
of two FMUs link into one program (with ``FMI2_FUNCTION_PREFIX``) without clashing names.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .explicit import ExplicitModel
from .frontend import ScalarVariable

#: Real parameters the glue adds to every model (name, start, unit, description).
GLUE_REALS = [
    ("rtol", 1e-6, "1", "Relative tolerance of the Dormand-Prince solver (solver = 1)"),
    ("atol", 1e-9, "", "Absolute tolerance of the Dormand-Prince solver (solver = 1), in each state's unit"),
]
#: Integer parameters the glue adds (name, start, min, max, description), in value-reference order
#: after the Reals; fmi2SetInteger refuses values outside [min, max] (None: unbounded).
GLUE_INTEGERS = [
    ("solver", 0, 0, 1, "Co-Simulation solver: 0 = fixed-step RK4, 1 = adaptive Dormand-Prince 5(4)"),
    ("n_substeps", 1, 1, None, "RK4 steps per communication step (solver = 0)"),
]


@dataclass(frozen=True)
class RealSlot:
    """One Real of the FMU, at value reference ``vr``; ``kind`` is its block in model.h."""

    vr: int
    name: str
    kind: str  # "parameter", "glue", "state", "derivative", "input", "output"
    unit: str
    description: str
    start: float | None
    output: bool = False
    state_vr: int | None = None  # for derivatives: the state's value reference
    tunable: bool = False  # a parameter an importer may change after initialization
    min: float | None = None  # declared bounds (inclusive; None: unbounded)
    max: float | None = None


def derivative_unit(unit: str) -> str:
    """Unit of d/dt of a quantity in ``unit`` (Modelica unit syntax): ``m`` → ``m/s``, ``m/s`` → ``m/s2``."""
    if not unit:
        return "1/s"
    if unit.endswith("/s"):
        return unit + "2"
    if "/" in unit:
        num, den = unit.split("/", 1)
        return f"{num}/{den}.s"
    return unit + "/s"


def real_slots(model: ExplicitModel) -> list[RealSlot]:
    """Every Real of the FMU in value-reference order (the layout of fmu/model.h)."""
    dae = model.dae
    slots: list[RealSlot] = []

    def add(var: ScalarVariable | None, kind, **kw):
        fields = dict(name=var.name, unit=var.unit, description=var.description, start=var.start,
                      output=var.output, tunable=var.tunable, min=var.min, max=var.max) if var is not None else {}
        fields.update(kw)
        slots.append(RealSlot(vr=len(slots), kind=kind, **fields))

    for var in dae.parameters:
        add(var, "parameter")
    for name, start, unit, description in GLUE_REALS:
        add(None, "glue", name=name, unit=unit, description=description, start=start)
    first_state = len(slots)
    for var in dae.states:
        add(var, "state", start=None)
    for k, var in enumerate(dae.states):
        add(None, "derivative", name=f"der({var.name})", unit=derivative_unit(var.unit),
            description=f"Time derivative of {var.name}", start=None, state_vr=first_state + k)
    for var in dae.inputs:
        add(var, "input")
    for k in model.output_index:
        add(dae.algebraics[k], "output", start=None)
    return slots


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


#: A definition at file scope in CasADi's output (functions and tables; bodies are indented).
_FILE_SCOPE_DEFINITION = re.compile(r"^(?!static\b)(?=(?:const )?(?:casadi_real|casadi_int|int|void|char)\b)", re.M)


def private_definitions(c_code: str) -> str:
    """CasADi's generated C with every file-scope definition made ``static``: its helpers
    (``casadi_sq``, ``casadi_fmax``, ...) and the API functions are global as generated."""
    return _FILE_SCOPE_DEFINITION.sub("static ", c_code)


def _bound(value: float | None, fallback: str) -> str:
    return fallback if value is None else repr(float(value))


def write_sources(model: ExplicitModel, guid: str, out: Path) -> list[Path]:
    """Write ``model.c`` and ``config.h`` into ``out``; return their paths."""
    import casadi as ca

    functions = [model.ode, model.outputs, model.initial, model.directional, model.initial_directional]
    gen = ca.CodeGenerator("model.c", {"casadi_real": "double", "casadi_int": "long long int", "with_export": False})
    for f in functions:
        gen.add(f)
    gen.generate(str(out) + "/")
    code = out / "model.c"
    code.write_text(private_definitions(code.read_text()))
    dae = model.dae
    slots = real_slots(model)
    starts = ", ".join(repr(float(s.start)) if s.start is not None else "0.0" for s in slots)
    names = ", ".join(_c_string(s.name) for s in slots)
    tunable = ", ".join("1" if s.tunable else "0" for s in slots)
    lows = ", ".join(_bound(s.min, "-DBL_MAX") for s in slots)
    highs = ", ".join(_bound(s.max, "DBL_MAX") for s in slots)
    sizes = {key: max(getattr(f, f"sz_{key}")() for f in functions) for key in ("arg", "res", "iw", "w")}
    config = f"""/* Generated by delta_cosim.fmu_build for {dae.name}; do not edit. */
#ifndef DELTA_COSIM_CONFIG_H
#define DELTA_COSIM_CONFIG_H

#define MODEL_IDENTIFIER {dae.name}
#define MODEL_NAME "{dae.name}"
#define MODEL_GUID "{guid}"

#define NP {len(dae.parameters)}  /* Modelica parameters */
#define NX {dae.x.numel()}  /* continuous states */
#define NU {dae.u.numel()}  /* inputs */
#define NY {len(model.output_index)}  /* algebraic outputs */

/* Work-array sizes of the generated functions (the largest of them). */
#define SZ_ARG {sizes['arg']}
#define SZ_RES {sizes['res']}
#define SZ_IW {sizes['iw']}
#define SZ_W {sizes['w']}

/* Start values and names of all Reals, by value reference; start values of the Integers. */
#define REAL_START_VALUES {{{starts}}}
#define REAL_VARIABLE_NAMES {{{names}}}
/* 1 for the tunable parameters (settable after initialization, between steps or in event mode). */
#define REAL_TUNABLE_FLAGS {{{tunable}}}
/* Declared min and max (modelDescription.xml) by value reference; DBL_MAX: unbounded. */
#define REAL_MIN_VALUES {{{lows}}}
#define REAL_MAX_VALUES {{{highs}}}
#define INTEGER_START_VALUES {{{", ".join(str(g[1]) for g in GLUE_INTEGERS)}}}
#define INTEGER_MIN_VALUES {{{", ".join("INT_MIN" if g[2] is None else str(g[2]) for g in GLUE_INTEGERS)}}}
#define INTEGER_MAX_VALUES {{{", ".join("INT_MAX" if g[3] is None else str(g[3]) for g in GLUE_INTEGERS)}}}
#define INTEGER_VARIABLE_NAMES {{{", ".join(_c_string(g[0]) for g in GLUE_INTEGERS)}}}

#endif
"""
    path = out / "config.h"
    path.write_text(config)
    return [out / "model.c", path]
