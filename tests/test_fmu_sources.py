"""The C sources every FMU carries: they build anywhere, export only the FMI functions, and link
with another FMU's sources into one program.

References: the FMI 2.0.0 and 2.0.5 headers as released and fmpy's copy (see
``tests/fixtures/FMI2_HEADERS.md``), ``nm`` for what an object defines, fmu/README.md's own recipe,
and the shipped binaries' results.
"""
import ctypes
import re
import shlex
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from delta_cosim.fmu_build.builder import ROOT
from delta_cosim.fmi import Instance
from delta_cosim.fmi.check import FMI2_COMMON, FMI2_CS, FMI2_ME
from delta_cosim.fmi.instance import fmi_callbacks, release_callbacks

pytestmark = pytest.mark.skipif(not (shutil.which("gcc") and shutil.which("nm")), reason="needs gcc and nm")

FMI2_FUNCTIONS = set(FMI2_COMMON + FMI2_CS + FMI2_ME)
FIXTURES = Path(__file__).with_name("fixtures")
HEADERS = {"2.0.0": FIXTURES / "fmi2.0.0", "2.0.5": FIXTURES / "fmi2.0.5", "fmpy": Path(fmpy.__file__).parent / "c-code"}
THETA0 = {"theta0[1]": 0.2, "theta0[2]": 0.7, "theta0[3]": 0.4}


def sources_of(fmu: Path, folder: Path) -> Path:
    """Unzip the FMU's sources/ into ``folder``; return that sources/ folder."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder, [n for n in z.namelist() if n.startswith("sources/")])
    return folder / "sources"


def defined_globals(binary: Path, dynamic: bool = False) -> set[str]:
    """The global symbols an object file (or, ``dynamic``, a shared library's export table) defines."""
    listing = subprocess.run(["nm", "-D" if dynamic else "-g", "--defined-only", str(binary)],
                             capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in listing.splitlines() if line.strip()}


def gcc(*args, cwd=None):
    result = subprocess.run(["gcc", *map(str, args)], capture_output=True, text=True, cwd=cwd)
    assert result.returncode == 0, result.stderr
    return result


#: Strict C99, every warning an error: what an importer's build may ask of the sources.
STRICT = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-fPIC"]


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_sources_compile_without_warnings_and_define_only_the_fmi_functions(name, request, tmp_path):
    # With the headers the builder uses; the standard's own 2.0.0 and 2.0.5 headers are compiled
    # against in the prefix test below.
    sources = sources_of(request.getfixturevalue(name), tmp_path)
    obj = tmp_path / "fmu.o"
    gcc("-c", *STRICT, f"-I{sources}", f"-I{HEADERS['fmpy']}", sources / "fmi2Functions.c", "-o", obj)
    assert defined_globals(obj) == FMI2_FUNCTIONS


def test_the_fmi3_layer_compiles_with_the_fmi_2_0_0_headers(rigid_fmu3, tmp_path):
    # It hands fmi2Instantiate its callbacks as an initialised struct: assigning FMI 2.0.0's const
    # members would not compile. (fmpy's folder supplies the FMI 3.0 headers.)
    sources = sources_of(rigid_fmu3, tmp_path)
    obj = tmp_path / "fmi3.o"
    gcc("-c", "-std=c99", "-fPIC", f"-I{sources}", f"-I{HEADERS['2.0.0']}", f"-I{HEADERS['fmpy']}",
        sources / "fmi3Functions.c", "-o", obj)
    assert defined_globals(obj) and all(name.startswith("fmi3") for name in defined_globals(obj))


def readme_recipe() -> str:
    """The rebuild command in fmu/README.md (the one ``cc`` line of its code blocks)."""
    text = (ROOT / "fmu" / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```\w*\n(.*?)```", text, re.S)
    commands = [line for block in blocks for line in block.splitlines() if line.startswith("cc ")]
    assert len(commands) == 1, commands
    return commands[0]


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs cc")
def test_the_readme_recipe_alone_rebuilds_the_binary(rigid_fmu, tmp_path):
    fmu = tmp_path / "fmu"
    with zipfile.ZipFile(rigid_fmu) as z:
        z.extractall(fmu, [n for n in z.namelist() if not n.startswith("binaries/")])
    library = fmu / "binaries" / fmpy.platform / ("DeltaRobotRigid" + fmpy.sharedLibraryExtension)
    library.parent.mkdir(parents=True)
    command = readme_recipe().replace("<fmi2 headers>", str(HEADERS["2.0.0"])).replace(
        "<Model>.so", str(library.relative_to(fmu)))
    result = subprocess.run(shlex.split(command), cwd=fmu, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert defined_globals(library, dynamic=True) == FMI2_FUNCTIONS
    rebuilt = tmp_path / "DeltaRobotRigid.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", fmu)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    runs = []
    for path in (rigid_fmu, rebuilt):
        inst = Instance(path, {**THETA0, "solver": 1})
        for _ in range(30):
            inst.step(1e-3)
        runs.append(inst.get("theta[1]", "theta[2]", "theta[3]", "p[3]"))
        inst.close()
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-12)
    assert np.max(np.abs(runs[0][:3] - list(THETA0.values()))) > 1e-3  # it moved


def _prefixed_run(lib, prefix: str, guid: str, values: dict[int, float], steps: int, out_vr: list[int]):
    """Instantiate, initialize and step one FMU of a linked binary through its prefixed functions."""
    from fmpy.fmi2 import fmi2CallbackFunctions

    def fn(name, restype, *argtypes):
        f = getattr(lib, prefix + name)
        f.restype, f.argtypes = restype, list(argtypes)
        return f

    c_void_p, c_int, c_double, c_uint = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_uint
    callbacks = fmi_callbacks(lambda *message: None)
    c = fn("fmi2Instantiate", c_void_p, ctypes.c_char_p, c_int, ctypes.c_char_p, ctypes.c_char_p,
           ctypes.POINTER(fmi2CallbackFunctions), c_int, c_int)(b"x", 1, guid.encode(), b"", ctypes.byref(callbacks), 0, 0)
    assert c
    refs, vals = list(values), list(values.values())
    assert fn("fmi2SetReal", c_int, c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t, ctypes.POINTER(c_double))(
        c, (c_uint * len(refs))(*refs), len(refs), (c_double * len(vals))(*vals)) == 0
    for name in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode"):
        assert fn(name, c_int, c_void_p)(c) == 0
    do_step = fn("fmi2DoStep", c_int, c_void_p, c_double, c_double, c_int)
    for k in range(steps):
        assert do_step(c, k * 1e-3, 1e-3, 1) == 0
    out = (c_double * len(out_vr))()
    assert fn("fmi2GetReal", c_int, c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t, ctypes.POINTER(c_double))(
        c, (c_uint * len(out_vr))(*out_vr), len(out_vr), out) == 0
    fn("fmi2FreeInstance", None, c_void_p)(c)
    release_callbacks(callbacks)
    return np.array(out)


def test_two_fmus_link_into_one_binary_with_function_prefixes(rigid_fmu, lumped_fmu, tmp_path):
    objects, expected, runs = [], [], {}
    outputs = ["theta[1]", "theta[2]", "theta[3]", "p[3]"]
    for path, headers in ((rigid_fmu, "2.0.0"), (lumped_fmu, "2.0.5")):  # (fmpy's copy ignores the prefix)
        model = path.stem
        sources = sources_of(path, tmp_path / model)
        obj = tmp_path / f"{model}.o"
        gcc("-c", *STRICT, f"-DFMI2_FUNCTION_PREFIX={model}_", f"-I{sources}",
            f"-I{HEADERS[headers]}", sources / "fmi2Functions.c", "-o", obj)
        assert defined_globals(obj) == {f"{model}_{f}" for f in FMI2_FUNCTIONS}
        objects.append(obj)
        inst = Instance(path, THETA0)
        runs[model] = (inst.md.guid, {inst.vr([n])[0]: v for n, v in THETA0.items()}, inst.vr(outputs))
        for _ in range(20):
            inst.step(1e-3)
        expected.append(inst.get(*outputs))
        inst.close()
    both = tmp_path / "both.so"
    gcc("-shared", *objects, "-o", both, "-lm")  # fails on any symbol the two define twice
    assert defined_globals(both, dynamic=True) == {f"{m}_{f}" for m in runs for f in FMI2_FUNCTIONS}
    lib = ctypes.CDLL(str(both))
    for (model, (guid, values, out_vr)), reference in zip(runs.items(), expected):
        np.testing.assert_allclose(_prefixed_run(lib, f"{model}_", guid, values, 20, out_vr), reference,
                                   rtol=0, atol=1e-12)
    assert not np.allclose(expected[0], expected[1])  # two different models answered
