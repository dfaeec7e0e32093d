"""The plant port contract and its one resolver: a port map in, a named plant layout out.

A plant FMU's variables play roles (:data:`ROLES`): torque inputs, joint-angle and joint-velocity
outputs, optional platform position and velocity outputs, start-angle and start-velocity
parameters. A scenario's ``plant.ports`` (or ``fmu check --map``) names the variables of each role;
:func:`resolve_layout` checks them against the FMU's variables and returns a :class:`PlantLayout`:
the inputs, the start parameters, and the outputs as named, sized slices of the output vector y
that one ``fmi2GetReal`` fills each step. Everything downstream (the controller stage, the
recorder, the limit check, the record, the compiled loop) reads y through these slices by name.

Kept free of heavy imports: the scenario schema reads the defaults here.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property


@dataclass(frozen=True)
class Role:
    """One role a plant variable plays.

    Attributes
    ----------
    name : str
        The field of ``plant.ports``.
    causality : str
        The FMI causality its variables must have (all are Reals).
    unit : str
        The unit its values are in.
    defaults : tuple of str
        This project's FMU variable names for it (joints, or axes x, y, z, 1..3).
    optional : bool
        Whether an FMU may lack it: ``auto`` then maps ``defaults`` only when the FMU has all of
        them (else none), where for a required role it maps them and they must exist.
    default : tuple of str, "auto" or None
        What a port map that does not mention the role maps (None: nothing).
    signal : str or None
        For outputs: the slice's name in the layout (and the record's signal name).
    """

    name: str
    causality: str
    unit: str
    defaults: tuple[str, ...]
    optional: bool = False
    default: tuple[str, ...] | str | None = "auto"
    signal: str | None = None


def _joints(name: str) -> tuple[str, str, str]:
    return tuple(f"{name}[{k}]" for k in (1, 2, 3))  # type: ignore[return-value]


#: Every role, inputs first, then outputs in the order they fill y, then start parameters.
ROLES = (
    Role("torque", "input", "N·m", _joints("tau")),
    Role("theta", "output", "rad", _joints("theta"), signal="theta"),
    Role("omega", "output", "rad/s", _joints("omega"), signal="omega"),
    Role("position", "output", "m", _joints("p"), optional=True, signal="p"),
    Role("velocity", "output", "m/s", _joints("v"), optional=True, default=None, signal="v"),
    Role("start", "parameter", "rad", _joints("theta0")),
    Role("start_velocity", "parameter", "rad/s", _joints("omega0"), optional=True),
)
ROLE = {role.name: role for role in ROLES}
#: FMI causality a variable mapped to each role must have.
PORT_CAUSALITY = {role.name: role.causality for role in ROLES}
#: This project's FMU variable names per role.
DEFAULT_PORTS = {role.name: role.defaults for role in ROLES}


@dataclass(frozen=True)
class Port:
    """The FMU variables mapped to one role: their names and value references, in joint order."""

    role: str
    names: tuple[str, ...]
    refs: tuple[int, ...]

    @property
    def unit(self) -> str:
        """The role's unit."""
        return ROLE[self.role].unit


@dataclass(frozen=True)
class Slice:
    """One named output of the layout: ``y[start:start + len(names)]``."""

    port: Port
    start: int

    @property
    def name(self) -> str:
        """The signal name (``theta``, ``omega``, ``p``, ``v``)."""
        return ROLE[self.port.role].signal

    @property
    def names(self) -> tuple[str, ...]:
        """The FMU variables read into it."""
        return self.port.names

    @property
    def refs(self) -> tuple[int, ...]:
        """Their value references."""
        return self.port.refs

    @property
    def slice(self) -> slice:
        """Its place in y."""
        return slice(self.start, self.start + len(self.port.names))

    @property
    def unit(self) -> str:
        """Its unit."""
        return self.port.unit


@dataclass(frozen=True)
class PlantLayout:
    """The resolved port map of one FMU: what the run writes, reads and sets.

    Attributes
    ----------
    torque : Port
        The torque inputs, N·m (one ``fmi2SetReal`` of u).
    outputs : tuple of Slice
        The outputs in the order one ``fmi2GetReal`` writes them into y: θ (rad), θ̇ (rad/s), then
        the mapped optional ones (p in m, v in m/s, base frame).
    start : Port
        The start-angle parameters, rad.
    start_velocity : Port or None
        The start-velocity parameters, rad/s; None when the FMU has none (it then starts at its own
        joint velocities).
    """

    torque: Port
    outputs: tuple[Slice, ...]
    start: Port
    start_velocity: Port | None = None

    def __getitem__(self, name: str) -> Slice:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"the plant layout has no output {name!r}; it has {', '.join(self.output_signals)}"
                           ) from None

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    @cached_property
    def _by_name(self) -> dict[str, Slice]:
        return {output.name: output for output in self.outputs}

    @cached_property
    def signal_slices(self) -> dict[str, slice]:
        """Each output's place in y by signal name, in y order (``theta``, ``omega``, ``p``, ``v``)."""
        return {output.name: output.slice for output in self.outputs}

    @property
    def output_signals(self) -> tuple[str, ...]:
        """The outputs' names, in y order."""
        return tuple(output.name for output in self.outputs)

    @property
    def theta(self) -> Slice:
        """The joint angles, rad."""
        return self["theta"]

    @property
    def omega(self) -> Slice:
        """The joint velocities, rad/s."""
        return self["omega"]

    @property
    def position(self) -> Slice | None:
        """The platform position, m, base frame; None when forward kinematics must supply it."""
        return self["p"] if "p" in self else None

    @property
    def n_out(self) -> int:
        """Length of y."""
        return sum(len(output.names) for output in self.outputs)

    @property
    def output_refs(self) -> tuple[int, ...]:
        """Value references of y, in order."""
        return tuple(ref for output in self.outputs for ref in output.refs)

    @property
    def output_names(self) -> tuple[str, ...]:
        """The FMU variable behind each entry of y (for messages: ``q3``, not ``theta[3]``)."""
        return tuple(name for output in self.outputs for name in output.names)

    @property
    def roles(self) -> tuple[str, ...]:
        """The roles mapped, in :data:`ROLES` order."""
        mapped = {self.torque.role, self.start.role, *(o.port.role for o in self.outputs)}
        if self.start_velocity is not None:
            mapped.add(self.start_velocity.role)
        return tuple(role.name for role in ROLES if role.name in mapped)


@dataclass(frozen=True)
class PortProblem:
    """Why one mapped variable does not fit its role: ``text`` names the variable and what is wrong."""

    role: str
    text: str

    def __str__(self) -> str:
        return f"{self.role}: {self.text}"


class PortsDoNotFit(Exception):
    """The port map does not fit the FMU; ``problems`` lists every variable that does not."""

    def __init__(self, problems: list[PortProblem]):
        super().__init__("; ".join(map(str, problems)))
        self.problems = problems


def article(word: str) -> str:
    """``"an"`` before a vowel (an Integer, an Enumeration), else ``"a"`` (a Real, a String)."""
    return "an" if word[:1].lower() in "aeiou" else "a"


def mapped_names(ports, role: Role, variables) -> tuple[str, ...] | None:
    """The names ``ports`` maps to ``role`` (its :attr:`Role.default` when it does not say): given
    ones as they are; ``"auto"`` the defaults, for an optional role only when ``variables`` (the
    FMU's names) has all of them; None when the role is not mapped."""
    names = getattr(ports, role.name, role.default) if ports is not None else role.default
    if names == "auto":
        if not role.optional or all(name in variables for name in role.defaults):
            return role.defaults
        return None
    return None if names is None else tuple(names)


def resolve_layout(ports, variables: dict, fmu_name: str) -> PlantLayout:
    """Check a port map against an FMU's variables and return its :class:`PlantLayout`.

    Parameters
    ----------
    ports : delta_cosim.scenario.PortMap or None
        The names per role (attributes named as the roles; ``"auto"`` as :func:`mapped_names`
        says); None maps this project's names.
    variables : dict of str to fmpy ScalarVariable
        The FMU's variables by name.
    fmu_name : str
        The FMU's file name, for the problems' text.

    Raises
    ------
    PortsDoNotFit
        With every mapped variable that is missing or not a Real of its role's causality.
    """
    problems: list[PortProblem] = []
    ports_by_role: dict[str, Port] = {}
    first_role: dict[str, str] = {}  # variable name -> the role that mapped it first
    for role in ROLES:
        names = mapped_names(ports, role, variables)
        if names is None:
            continue
        refs = []
        for name in names:
            var = variables.get(name)
            if var is None:
                hint = ", ".join(sorted(n for n, v in variables.items() if v.causality == role.causality)[:8])
                problems.append(PortProblem(role.name, f"{name!r} not found in {fmu_name}; its {role.causality}"
                                                       f" variables include: {hint or 'none'}"))
            elif var.causality != role.causality or var.type != "Real":
                problems.append(PortProblem(role.name, f"{name!r} is {article(var.type)} {var.type} {var.causality},"
                                                       f" need a Real {role.causality}"))
            elif name in first_role:
                where = "twice in it" if first_role[name] == role.name else f"already as {first_role[name]}"
                problems.append(PortProblem(role.name, f"{name!r} is mapped {where}; each port needs its own variable"))
            else:
                first_role[name] = role.name
                refs.append(var.valueReference)
        ports_by_role[role.name] = Port(role.name, names, tuple(refs))
    if problems:
        raise PortsDoNotFit(problems)
    outputs, start = [], 0
    for role in ROLES:
        if role.causality == "output" and role.name in ports_by_role:
            outputs.append(Slice(ports_by_role[role.name], start))
            start += len(outputs[-1].names)
    return PlantLayout(ports_by_role["torque"], tuple(outputs), ports_by_role["start"],
                       ports_by_role.get("start_velocity"))
