"""The plant port contract: the roles a plant FMU's variables play, the causality each role needs,
and this project's FMU variable names, which are the defaults of a scenario's ``plant.ports``.

Kept free of heavy imports: ``delta-cosim fmu check`` and the scenario schema both read it.
"""

#: FMI causality a variable mapped to each role must have.
PORT_CAUSALITY = {"torque": "input", "theta": "output", "omega": "output", "position": "output", "start": "parameter",
                  "start_velocity": "parameter"}

#: This project's FMU variable names per role, joints (or axes) 1, 2, 3. Units: torque N·m,
#: theta rad, omega rad/s, position m in the base frame, start rad.
DEFAULT_PORTS = {
    "torque": ("tau[1]", "tau[2]", "tau[3]"),
    "theta": ("theta[1]", "theta[2]", "theta[3]"),
    "omega": ("omega[1]", "omega[2]", "omega[3]"),
    "start": ("theta0[1]", "theta0[2]", "theta0[3]"),
}

#: The platform-position outputs that ``position: auto`` looks for.
DEFAULT_POSITION = ("p[1]", "p[2]", "p[3]")

#: The start-velocity parameters (rad/s) that ``start_velocity: auto`` looks for. Optional, unlike
#: ``start``: an FMU without them starts at its own joint velocities (ours: at rest).
DEFAULT_START_VELOCITY = ("omega0[1]", "omega0[2]", "omega0[3]")


def auto_names(defaults: tuple[str, ...], variables) -> tuple[str, ...] | None:
    """``defaults`` when every one of them is among ``variables`` (names), else None: what ``auto`` maps."""
    return defaults if all(name in variables for name in defaults) else None
