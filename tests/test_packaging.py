"""What an installed package needs besides its Python modules is declared to be shipped with it."""
import os
import tomllib
from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "delta_cosim"


def test_every_c_source_and_model_in_the_package_is_declared_package_data():
    # The compiled loop, noise draws, Model Exchange stepper, metrics kernel and CSV formatter are
    # built from their C sources on first use, and the plant FMUs from the Modelica models and the
    # FMI glue: a wheel without one of them fails only when that part first runs.
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    needed = [Path(folder) / name for folder, _, names in os.walk(PACKAGE, followlinks=True)  # glue/, modelica/: links
              for name in names if name.endswith((".c", ".h", ".mo"))]
    assert any(p.name == "me_stepper.c" for p in needed) and any(p.suffix == ".mo" for p in needed)
    missing = []
    for path in needed:
        relative = path.relative_to(ROOT)
        packages = [(name, pattern) for name, patterns in declared.items() for pattern in patterns
                    if relative.as_posix().startswith(name.replace(".", "/") + "/")]
        if not any(fnmatch(relative.relative_to(Path(*name.split("."))).as_posix(), pattern) for name, pattern in packages):
            missing.append(relative.as_posix())
    assert missing == []
