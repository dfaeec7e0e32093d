"""Modelica front end: a ``.mo`` file → a flat DAE in CasADi SX, with the variables' metadata.

This is the only module that knows about pymoca; another Modelica compiler can replace it as long as
it returns a :class:`FlatDae`. The DAE is the residual form ``r(t, ẋ, x, z, u, p) = 0`` of the model
equations plus the residual of its ``initial equation`` section.

Modelica subset (pymoca 0.12): one top-level class per file (the file's stem is the class name),
``extends`` of such classes, array states, single-level ``for`` equations, element-wise matrix
definitions, and scalar-output functions that are themselves top-level classes in their own file.

A parameter is FMI-``tunable`` (an importer may change it between communication steps or in event
mode) when its declaration carries the vendor annotation ``annotation(__DeltaCosim(tunable = true))``;
every other parameter is ``fixed``. pymoca parses component annotations but does not keep them, so
:func:`tunable_parameters` reads them from the source text.

A variable's Modelica ``min``/``max`` attributes (numbers) are kept as its FMI ``min``/``max``; a
parameter's or input's default must lie within them, or the build stops naming the declaration.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError
from ..textfile import read_utf8


class ModelicaError(DeltaCosimError):
    """The Modelica source cannot be compiled (syntax, unsupported construct, unbalanced model)."""


def model_text(path: Path) -> str:
    """The Modelica file ``path`` as text (UTF-8, as Modelica 3 specifies); every read of a model goes here,
    so a missing, unreadable or non-UTF-8 model is a located :class:`ModelicaError`."""
    return read_utf8(path, "Modelica", ModelicaError)


@dataclass(frozen=True)
class ScalarVariable:
    """One scalar of a Modelica variable, named as FMI structured names (``theta[2]``).

    ``role`` is one of ``"parameter"``, ``"input"``, ``"state"``, ``"algebraic"``; ``output`` says
    whether the Modelica variable is declared ``output``. ``start`` is the default value of a
    parameter or input (``None`` for computed variables). ``tunable`` marks a parameter an importer
    may change after initialization (see the module docstring). ``min``/``max`` are the declared
    bounds in ``unit`` (inclusive, as in Modelica and FMI), ``None`` where the source gives none.
    """

    name: str
    role: str
    output: bool
    unit: str
    description: str
    start: float | None = None
    tunable: bool = False
    min: float | None = None
    max: float | None = None


@dataclass
class FlatDae:
    """A flattened Modelica model as SX symbols and residuals (see the module docstring)."""

    name: str
    description: str
    files: list[Path]
    t: object
    x: object
    dx: object
    z: object
    u: object
    p: object
    residual: object
    initial_residual: object
    states: list[ScalarVariable] = field(default_factory=list)
    algebraics: list[ScalarVariable] = field(default_factory=list)
    inputs: list[ScalarVariable] = field(default_factory=list)
    parameters: list[ScalarVariable] = field(default_factory=list)


def _install_casadi_div_shim() -> None:
    """Make pymoca work on casadi 3.8.

    pymoca 0.12 maps Modelica ``/`` to ``MX.__div__``, which casadi 3.8 removed in favour of
    ``__truediv__`` (the Python 3 name). This is the project's only place for that shim.
    """
    import casadi

    if not hasattr(casadi.MX, "__div__"):
        casadi.MX.__div__ = casadi.MX.__truediv__


# Constructs pymoca 0.12 parses but cannot compile, found by a line scan so the error can name the line.
_UNSUPPORTED = [
    (re.compile(r"\{\s*\{"), "matrix literal {{...}}"),
    (re.compile(r"\{[^}]*\bfor\b[^}]*\bin\b"), "array comprehension {... for i in ...}"),
    (re.compile(r"^\s*(package|within)\b"), "package (put each class in its own top-level file)"),
    (re.compile(r"^\s*(elsewhen|when)\b"), "when clause (discrete events)"),
    (re.compile(r"\b(reinit|pre|edge|change|sample|initial|terminal|delay)\s*\("), "event or delay operator {0}()"),
    (re.compile(r"\bconnect\s*\("), "connect equation (write the equations out)"),
]
# Array outputs are fine in models; only a function's must be scalar.
_UNSUPPORTED_IN_FUNCTIONS = [
    (re.compile(r"^\s*output\s+\w+\s+\w+\s*\["), "array-valued output (functions must return a scalar)"),
]
# A use of the Modelica Standard Library (`import Modelica.Constants.pi;`, `Modelica.Units.SI.Angle`,
# `extends Modelica.Icons.Example;`); `annotation(uses(Modelica(version=...)))` names no class and passes.
_MSL = re.compile(r"\bimport\s+Modelica\b[\w.]*|(?<![\w.])Modelica(?:\s*\.\s*\w+)+")
_FOR_OPEN = re.compile(r"^\s*for\b.*\bloop\b")
_FOR_CLOSE = re.compile(r"^\s*end\s+for\s*;")


def check_subset(path: Path) -> None:
    """Raise :class:`ModelicaError` naming ``file:line`` for a construct outside the pymoca subset."""
    depth = 0
    text = model_text(path)
    is_function = re.search(r"^\s*function\b", text, re.MULTILINE) is not None
    unsupported = _UNSUPPORTED + (_UNSUPPORTED_IN_FUNCTIONS if is_function else [])
    for number, line in enumerate(text.splitlines(), start=1):
        code = line.split("//", 1)[0]
        if msl := _MSL.search(_STRING.sub('""', code)):
            raise ModelicaError(
                f"{path}:{number}: '{' '.join(msl.group(0).split())}' uses the Modelica Standard Library, which is"
                " outside the subset delta-cosim compiles; write what it provides into the model (e.g. a constant"
                " such as pi), or export the model as an FMU with OpenModelica or Dymola and use that as the plant"
                f" (plant: {{fmu: {path.stem}.fmu}})")
        for pattern, construct in unsupported:
            if match := pattern.search(code):
                construct = construct.format(*match.groups())
                raise ModelicaError(f"{path}:{number}: unsupported Modelica construct: {construct}; "
                                    "rewrite it within the subset described in modelica/README.md")
        if _FOR_OPEN.search(code):
            depth += 1
            if depth > 1:
                raise ModelicaError(f"{path}:{number}: unsupported Modelica construct: nested for loop; "
                                    "unroll the inner loop into explicit equations")
        elif _FOR_CLOSE.search(code):
            depth -= 1


def source_files(path: Path) -> list[Path]:
    """The model file followed by every file of its folder whose class it uses, transitively.

    Classes are found by name: a class ``X`` used in the source lives in ``X.mo`` beside it.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise ModelicaError(f"{path}: no such Modelica file; pass the path of a .mo file")
    available = {f.stem: f for f in path.parent.glob("*.mo")}
    found, todo = [path], [path]
    while todo:
        words = set(re.findall(r"\b[A-Za-z_]\w*\b", model_text(todo.pop())))
        for word in sorted(words & available.keys()):
            if available[word] not in found:
                found.append(available[word])
                todo.append(available[word])
    return found


# One parameter declaration up to its ';' (strings may hold ';'), and the tunable marker inside it.
_PARAMETER_DECLARATION = re.compile(r'\bparameter\s+Real\s+(\w+)((?:[^;"]|"(?:[^"\\]|\\.)*")*);')
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')
_TUNABLE = re.compile(r"\bannotation\s*\(\s*__DeltaCosim\s*\(\s*tunable\s*=\s*true\s*\)\s*\)")


def tunable_parameters(files: list[Path]) -> set[str]:
    """Names of the Real parameters declared with ``annotation(__DeltaCosim(tunable = true))``.

    One parameter per declaration (the subset's style); ``//`` comments are ignored.
    """
    names = set()
    for path in files:
        code = "\n".join(line.split("//", 1)[0] for line in model_text(path).splitlines())
        for match in _PARAMETER_DECLARATION.finditer(code):
            if _TUNABLE.search(_STRING.sub('""', match.group(2))):
                names.add(match.group(1))
    return names


def _parse(files: list[Path]):
    from pymoca import parser

    tree = None
    for f in files:
        check_subset(f)
        try:
            parsed = parser.parse_file(f)
        except parser.ModelicaSyntaxError as exc:
            raise ModelicaError(f"{f}:{exc.lineno}: Modelica syntax error: {exc.msg}; fix the source") from None
        if tree is None:
            tree = parsed
        else:
            tree.extend(parsed)
    return tree


def _scalar_names(name: str, shape: tuple[int, int]) -> list[str]:
    """FMI structured names in CasADi's column-major ``veccat`` order."""
    rows, cols = shape
    if rows * cols == 1:
        return [name]
    if cols == 1:
        return [f"{name}[{i + 1}]" for i in range(rows)]
    return [f"{name}[{i + 1},{j + 1}]" for j in range(cols) for i in range(rows)]


def _scalars(variables, role, symbols, outputs, files, tunable=frozenset()) -> list[ScalarVariable]:
    out = []
    for var in variables:
        name = var.symbol.name()
        sym = symbols.get(name)
        unit = (getattr(sym, "unit", None) and sym.unit.value) if sym is not None else None
        description = sym.comment if sym is not None else ""
        n = var.symbol.numel()
        values = None
        if role in ("parameter", "input"):
            raw = var.value if role == "parameter" else var.start
            values = _per_scalar(raw, n, f"{files[0]}: {role} {name}")
        # pymoca gives -inf/inf for an absent bound (a number, or a list for an array without `each`).
        low = _bound(var.min, n, f"{files[0]}: min of {role} {name}")
        high = _bound(var.max, n, f"{files[0]}: max of {role} {name}")
        for k, scalar in enumerate(_scalar_names(name, var.symbol.shape)):
            start = None if values is None else float(values[k])
            bounds = [float(b[k]) if np.isfinite(b[k]) else None for b in (low, high)]
            _check_bounds(scalar, start, *bounds, unit or "", files)
            out.append(ScalarVariable(scalar, role, name in outputs, unit or "", description or "", start,
                                      tunable=name in tunable, min=bounds[0], max=bounds[1]))
    return out


def _per_scalar(raw, n: int, name: str) -> np.ndarray:
    """A value or attribute as ``n`` floats in CasADi's column-major order (a scalar is broadcast)."""
    values = np.array(_numeric(raw, name), dtype=float).ravel(order="F")
    return np.broadcast_to(values, (n,)) if values.size == 1 else values


def _bound(raw, n: int, name: str) -> np.ndarray:
    """A ``min`` or ``max`` attribute as ``n`` floats (NaN: no bound). A bound that depends on other
    parameters is left out: FMI bounds are numbers, and the importer may change those parameters."""
    try:
        return _per_scalar(raw, n, name)
    except ModelicaError:
        return np.full(n, np.nan)


def _check_bounds(name, start, low, high, unit, files) -> None:
    """Refuse bounds that exclude every value, or a default outside them (FMI 2.0: min <= start <= max)."""
    unit = f" {unit}" if unit not in ("", "1") else ""
    shown = " and ".join(f"{key} = {bound:g}" for key, bound in (("min", low), ("max", high)) if bound is not None)
    if low is not None and high is not None and low > high:
        problem, fix = f"{name} declares {shown}{unit}, an empty range", "fix the bounds"
    elif start is not None and ((low is not None and start < low) or (high is not None and start > high)):
        problem = f"the default {start:g}{unit} of {name} lies outside its {shown}{unit}"
        fix = "change the default or the bounds"
    else:
        return
    raise ModelicaError(f"{_declaration(name.split('[', 1)[0], files)}: {problem}; {fix}")


def _declaration(name: str, files: list[Path]) -> str:
    """``file:line`` of the declaration of component ``name`` (else the model file)."""
    pattern = re.compile(rf"^\s*(?:(?:parameter|input|output|constant|discrete)\s+)*Real\s+{re.escape(name)}\b")
    for path in files:
        for number, line in enumerate(model_text(path).splitlines(), start=1):
            if pattern.search(line):
                return f"{path}:{number}"
    return str(files[0])


def _numeric(value, name):
    """A parameter value as a float array; a value that depends on other parameters is refused."""
    import casadi as ca

    try:
        if isinstance(value, (list, tuple)):
            return [float(ca.evalf(ca.MX(v))) if isinstance(v, ca.MX) else float(v) for v in value]
        return float(ca.evalf(value)) if isinstance(value, ca.MX) else float(value)
    except RuntimeError:
        raise ModelicaError(f"{name}: its value depends on other parameters; write the expression "
                            "into the equations instead (exposed parameters must be independent)") from None


def load_modelica(path: Path | str) -> FlatDae:
    """Compile the Modelica model in ``path`` (class name = file stem) into a :class:`FlatDae`.

    Raises
    ------
    ModelicaError
        With ``file:line`` for syntax errors and constructs outside the subset, else with the file
        and pymoca's own message.
    """
    from pymoca import ast as mast
    from pymoca import tree as mtree
    from pymoca.backends.casadi.api import generate_model

    _install_casadi_div_shim()
    path = Path(path).resolve()
    files = source_files(path)
    name = path.stem
    tree = _parse(files)
    if name not in tree.classes:
        raise ModelicaError(f"{path}: the file defines no class named {name}; one class per file, named as the file")
    try:
        model = generate_model(tree, name, {"expand_mx": True})
        flat = mtree.flatten(tree, mast.ComponentRef.from_string(name)).classes[name]
    except ModelicaError:
        raise
    except Exception as exc:  # pymoca reports unsupported input with assorted exception types
        message = " ".join(str(exc).split()) or type(exc).__name__
        hint = "stay within the subset described in modelica/README.md"
        if isinstance(exc, KeyError) and re.fullmatch(r"'\w+'", message):  # pymoca's lookup of an undeclared name
            message = f"unknown name {message} (not declared in {name} or what it extends)"
            hint = "declare it or correct its spelling"
        elif missing := re.search(r"Extends name ([\w.]+) not found", message):
            hint = f"put class {missing.group(1)} in {missing.group(1)}.mo beside {path.name}"
        raise ModelicaError(f"{_locate(message, files)}: pymoca cannot compile {name}: {message}; {hint}") from None
    return _to_flat_dae(model, flat, name, tree.classes[name].comment or "", files)


def _locate(message: str, files: list[Path]) -> str:
    """``file:line`` of the first use of the name a pymoca message complains about (else the model file)."""
    match = (re.search(r"unknown name '(\w+)'", message) or re.fullmatch(r"'(\w+)'", message)
             or re.search(r"Unknown function (\w+)", message) or re.search(r"Extends name ([\w.]+) not found", message))
    if match:
        word = re.compile(rf"\b{re.escape(match.group(1))}\b")
        for path in files:
            for number, line in enumerate(model_text(path).splitlines(), start=1):
                if word.search(line.split("//", 1)[0]) and not re.match(r"^\s*(model|function)\b", line):
                    return f"{path}:{number}"
    return str(files[0])


def _start_values(model, p):
    """The states' ``start`` attributes as SX in the parameters: the initial state when a model has
    no ``initial equation`` section (a start may be an expression such as ``start = theta0``)."""
    import casadi as ca

    starts = []
    for var in model.states:
        value = var.start if isinstance(var.start, ca.MX) else ca.MX(ca.DM(np.array(var.start, dtype=float)))
        shape = var.symbol.shape
        starts.append(ca.repmat(value, *shape) if value.numel() == 1 else ca.reshape(value, shape))
    params = [v.symbol for v in model.parameters]
    # pymoca's parameters are MX symbols; an expanded Function maps them onto our SX vector p.
    start = ca.Function("start", params, [ca.veccat(*starts)]).expand()
    offsets = np.cumsum([0] + [s.numel() for s in params]).tolist()
    # Function.call returns the list of outputs (a plain call with one output would return the SX
    # itself, and indexing it would keep only the first state's start).
    return ca.SX(start.call(ca.vertsplit(p, offsets) if params else [])[0])


def _to_flat_dae(model, flat, name, description, files) -> FlatDae:
    import casadi as ca

    symbols, outputs = flat.symbols, set(model.outputs)
    groups = {key: getattr(model, key) for key in ("states", "alg_states", "inputs", "constants", "parameters")}

    def sym(tag, variables):
        n = sum(v.symbol.numel() for v in variables)
        return ca.SX.sym(tag, n)

    t = ca.SX.sym("t")
    x, z = sym("x", groups["states"]), sym("z", groups["alg_states"])
    u, p = sym("u", groups["inputs"]), sym("p", groups["parameters"])
    dx = ca.SX.sym("dx", x.numel())
    constants = np.concatenate([np.array(_numeric(c.value, f"{files[0]}: constant {c.symbol.name()}"),
                                         dtype=float).ravel(order="F")
                                for c in groups["constants"]] or [np.zeros(0)])
    args = [t, x, dx, z, u, ca.DM(constants), p]
    residual = model.dae_residual_function(*args)
    initial = model.initial_residual_function(*args) if model.initial_equations else x - _start_values(model, p)
    return FlatDae(
        name=name, description=description, files=files, t=t, x=x, dx=dx, z=z, u=u, p=p,
        residual=ca.SX(residual), initial_residual=ca.SX(initial),
        states=_scalars(groups["states"], "state", symbols, outputs, files),
        algebraics=_scalars(groups["alg_states"], "algebraic", symbols, outputs, files),
        inputs=_scalars(groups["inputs"], "input", symbols, outputs, files),
        parameters=_scalars(groups["parameters"], "parameter", symbols, outputs, files, tunable_parameters(files)),
    )
