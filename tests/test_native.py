"""Native builds (``delta_cosim.native``): one compiler command for laws, the compiled loop and FMUs,
and the compiled loop's contract with Python checked at load.

References: the analytic solution of a one-state model for the FMU built with ``$CC``, the default
compiler's build of the same law, and CasADi's own Function for the law's declared argument order.
"""
import ctypes
import math
import shutil

import numpy as np
import pytest

from delta_cosim import native
from delta_cosim.cli import main
from delta_cosim.control import get_law
from delta_cosim.cosim import fastloop
from delta_cosim.fmi import Instance

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

DECAY = """model Decay
  parameter Real m(unit="s", min=0) = 0.5 "time constant";
  Real x(start=1, fixed=true);
equation
  der(x) = -x/m;
end Decay;
"""


def test_cc_with_flags_builds_an_fmu_that_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CC", "gcc -std=c11")
    assert native.compiler_command() == ["gcc", "-std=c11"]
    model = tmp_path / "Decay.mo"
    model.write_text(DECAY)
    assert main(["fmu", "build", str(model), "--out", str(tmp_path / "out")]) == 0
    fmu = tmp_path / "out" / "Decay.fmu"
    assert str(fmu) in capsys.readouterr().out and fmu.is_file()
    inst = Instance(fmu, {"solver": 1, "rtol": 1e-10, "atol": 1e-12})
    for _ in range(100):
        inst.step(1e-3)
    assert inst.get("x")[0] == pytest.approx(math.exp(-0.1 / 0.5), rel=1e-8)
    inst.close()


def test_cc_with_flags_compiles_the_laws(tmp_path, monkeypatch):
    default = get_law("pid").compiled()
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "gcc -std=c11")
    from delta_cosim.control.laws import PID

    law = PID()  # a fresh law object: nothing cached in this process
    flagged = law.compiled()
    assert flagged.library_path is not None and flagged.library_path.parent == tmp_path / "laws"
    assert flagged.library_path.name != default.library_path.name  # the command is part of the key
    a, b = default.function, flagged.function
    x = [np.linspace(0.1, 0.9, a.nnz_in(i)) for i in range(a.n_in())]
    for out_a, out_b in zip(a.call(x), b.call(x)):
        np.testing.assert_array_equal(np.asarray(out_a), np.asarray(out_b))


def test_a_missing_compiler_is_a_one_line_error_naming_the_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CC", "no-such-cc-delta-cosim -O2")
    model = tmp_path / "Decay.mo"
    model.write_text(DECAY)
    assert main(["fmu", "build", str(model), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no C compiler found (no-such-cc-delta-cosim -O2)" in err and "set CC" in err


def test_the_compiled_loop_struct_matches_its_python_mirror():
    lib = fastloop.library()
    size, fields = fastloop.c_layout(lib)
    assert size == ctypes.sizeof(fastloop.Loop)
    assert fields == {name: getattr(fastloop.Loop, name).offset for name, _ in fastloop.Loop._fields_}
    fastloop.check_mirror(lib)


def test_a_mirror_that_drifted_from_the_c_struct_is_refused(monkeypatch):
    lib = fastloop.library()
    fields = list(fastloop.Loop._fields_)
    fields[6], fields[7] = fields[7], fields[6]  # n_out and n_in swapped: same size, other offsets

    class Drifted(ctypes.Structure):
        _fields_ = fields

    monkeypatch.setattr(fastloop, "Loop", Drifted)
    with pytest.raises(RuntimeError, match="does not mirror"):
        fastloop.check_mirror(lib)


def test_every_failure_code_of_the_c_loop_has_one_name():
    lib = fastloop.library()
    names = []
    while (name := lib.cosim_failure(len(names))) is not None:
        names.append(name.decode())
    assert names == ["ok", "fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "limit", "law", "stopped"]


@pytest.mark.parametrize("name", ["pid", "pd-smc", "pd-asmc", "ismc"])
def test_the_law_arguments_follow_the_law_declared_names(name):
    law = get_law(name)
    kernel = law.compile()
    inputs, outputs = fastloop.law_arguments(ctypes.CDLL(str(kernel.library_path)), law.c_name, kernel)
    function = law.function
    assert inputs == [getattr(kernel, n).ctypes.data for n in function.name_in()]
    assert outputs == [getattr(kernel, n).ctypes.data for n in function.name_out()]
