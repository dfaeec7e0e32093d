"""The inspection text of a law (``delta-cosim law show NAME``): ports, gains, expressions, C."""
from __future__ import annotations

from types import SimpleNamespace

import casadi as ca

from .signals import INPUTS, OUTPUTS, joint_symbols, port_size


def display_symbols(law) -> tuple[ca.SX, ca.SX, ca.SX, SimpleNamespace]:
    """Joint-numbered symbols e1.., de1.., z1.. and gains (Kp1..) for printing a law's expressions."""
    z = ca.vertcat(*[ca.SX.sym(f"z{i + 1}") for i in range(law.state_size)]) if law.state_size else ca.SX(0, 1)
    g = SimpleNamespace(**{name: joint_symbols(name) for name in law.gain_names})
    return joint_symbols("e"), joint_symbols("de"), z, g


def rows(label: str, expression: ca.SX) -> list[str]:
    """One line per joint: ``  label1 = <expression>`` with CasADi's printing of the element."""
    return [f"  {label}{i + 1} = {_strip(str(expression[i]))}" for i in range(expression.numel())]


def _strip(text: str) -> str:
    # CasADi wraps every binary operation in parentheses; the outermost pair carries nothing.
    if text.startswith("(") and text.endswith(")"):
        depth = 0
        for k, ch in enumerate(text):
            depth += (ch == "(") - (ch == ")")
            if depth == 0 and k < len(text) - 1:
                return text
        return text[1:-1]
    return text


def _unit(port, law) -> str:
    if port.name in ("state", "state_next"):
        return law.state_unit
    if port.name == "S":
        return law.surface_unit
    return port.unit


def law_text(law, include_c: bool = False) -> str:
    """The full inspection text of ``law``; with ``include_c`` the generated C is appended."""
    n_gains = len(law.gains)
    lines = [f"law {law.name}: {law.title}", f"source: {law.source}", "",
             "signature: (" + ", ".join(p.name for p in INPUTS) + ") -> (" + ", ".join(p.name for p in OUTPUTS) + ")"]
    for heading, ports in (("inputs:", INPUTS), ("outputs:", OUTPUTS)):
        lines.append(heading)
        for port in ports:
            size = port_size(port, law.state_size, n_gains)
            lines.append(f"  {port.name:<10} [{size:>2}]  {_unit(port, law):<14} {port.meaning}")
    lines.append("gains (per joint; default, unit, meaning):")
    for gain in law.gains:
        lines.append(f"  {gain.name:<6} = {gain.default:<10g} {gain.unit:<12} {gain.meaning}")
    lines += ["", "errors: e = theta_d - theta (rad), de = dtheta_d - dtheta (rad/s), "
              "dde = ddtheta_d - ddtheta (rad/s²), z = state", *law.expression_lines(), ""]
    function = law.function
    compiled = law.compiled()
    lines.append(f"operation count: {function.n_instructions()} instructions, {function.n_nodes()} nodes "
                 f"(nominal M, C, G included)")
    lines.append(f"generated C: {compiled.c_path}")
    lines.append(f"compiled library: {compiled.library_path or 'none (no compiler; CasADi Function used)'}")
    text = "\n".join(lines)
    if include_c:
        text += "\n\n" + compiled.c_path.read_text()
    return text
