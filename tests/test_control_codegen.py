"""Generated C of every law: compiled == symbolic, allocation-free kernels, caching, fallback."""
import warnings

import casadi as ca
import numpy as np
import pytest

from delta_cosim import DeltaGeometry, NominalModel
from delta_cosim.control import CompilerMissingWarning, available_laws, get_law
from delta_cosim.control import codegen
from delta_cosim.control.verify import evaluate, workspace_states

GEOMETRY = DeltaGeometry.paper()
NOMINAL = NominalModel(GEOMETRY)


def _random_gains(law, rng):
    """Admissible random gains around the defaults (each joint different)."""
    gains = {}
    for g in law.gains:
        base = max(g.default, g.minimum + 0.5)
        gains[g.name] = base * rng.uniform(0.5, 2.0, 3) + (g.minimum if g.minimum > 0 else 0.0)
    return gains


def _load(kernel, states, k):
    for name in ("theta", "dtheta", "theta_d", "dtheta_d", "ddtheta_d", "state"):
        getattr(kernel, name)[:] = getattr(states, name)[k]


@pytest.mark.parametrize("name", available_laws())
def test_compiled_equals_symbolic_at_random_points(name):
    law = get_law(name)
    rng = np.random.default_rng(1)
    gains = _random_gains(law, rng)
    payload = NominalModel(GEOMETRY, payload=0.3, Im=1e-4, kr=2.0)  # non-default nominal parameters
    kernel = law.compile(gains=gains, nominal=payload, dt=2e-3)
    assert kernel.library_path is not None and kernel.library_path.exists()
    assert kernel.c_path.read_text().count(law.c_name) > 0
    states = workspace_states(GEOMETRY, 40, law.state_size, seed=3)
    reference = evaluate(law.function, states, law.gain_vector(gains), payload.parameter_vector(), 2e-3)
    for k in range(40):
        _load(kernel, states, k)
        kernel()
        for out, ref in zip((kernel.tau, kernel.S, kernel.state_next), reference):
            np.testing.assert_allclose(out, ref[k], rtol=0, atol=1e-12 * max(1.0, np.abs(ref[k]).max(initial=0)))


@pytest.mark.parametrize("name", ["pid", "ismc"])
def test_kernel_is_stateless_and_returns_its_state(name):
    law = get_law(name)
    kernel = law.compile(dt=1e-3)
    states = workspace_states(GEOMETRY, 2, law.state_size, seed=5)
    outputs = []
    for k in (0, 1, 0):  # another state in between must not change the result for the first
        _load(kernel, states, k)
        kernel()
        outputs.append((kernel.tau.copy(), kernel.state_next.copy()))
    np.testing.assert_array_equal(outputs[0][0], outputs[2][0])
    np.testing.assert_array_equal(outputs[0][1], outputs[2][1])
    e = states.theta_d[0] - states.theta[0]
    np.testing.assert_allclose(outputs[0][1], states.state[0] + 1e-3 * e, rtol=1e-14)  # z + e·dt
    # A second kernel of the same law does not share buffers with the first.
    other = law.compile(dt=1e-3)
    other()
    assert not np.shares_memory(other.tau, kernel.tau)
    np.testing.assert_array_equal(kernel.tau, outputs[2][0])


def test_pid_kernel_matches_hand_formula():
    kernel = get_law("pid").compile(gains={"Kp": 2.0, "KI": 3.0, "Kd": [0.5, 0.6, 0.7]}, dt=0.01)
    kernel.theta[:] = [0.1, 0.2, 0.3]
    kernel.theta_d[:] = [0.2, 0.1, 0.3]
    kernel.dtheta_d[:] = [1.0, 0.0, -1.0]
    kernel.state[:] = [0.01, 0.02, 0.03]
    kernel()
    e, de = np.array([0.1, -0.1, 0.0]), np.array([1.0, 0.0, -1.0])
    np.testing.assert_allclose(kernel.tau, 2.0 * e + 3.0 * kernel.state + np.array([0.5, 0.6, 0.7]) * de, rtol=1e-14)
    np.testing.assert_allclose(kernel.state_next, kernel.state + 0.01 * e, rtol=1e-14)
    np.testing.assert_array_equal(kernel.S, 0.0)


def test_buffers_cannot_be_rebound():
    kernel = get_law("pd-smc").compile()
    with pytest.raises(AttributeError):
        kernel.theta = np.zeros(3)


def test_cache_reuses_library(tmp_path, monkeypatch):
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 3)
    f = ca.Function("cache_probe", [x], [ca.sin(x) * 2])
    first = codegen.compile_function(f)
    stamp = first.library_path.stat().st_mtime_ns
    second = codegen.compile_function(f)
    assert second.library_path == first.library_path and second.library_path.stat().st_mtime_ns == stamp
    assert first.library_path.parent == tmp_path / "laws"
    changed = codegen.compile_function(ca.Function("cache_probe", [x], [ca.cos(x) * 2]))
    assert changed.library_path != first.library_path  # new content, new hash


def test_missing_compiler_falls_back_with_one_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler-delta-cosim")
    monkeypatch.setattr(codegen, "_warned_fallback", False)
    x = ca.SX.sym("x", 2)
    functions = [ca.Function("fallback_probe", [x], [x * k]) for k in (2.0, 3.0)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compiled = [codegen.compile_function(f) for f in functions]
    assert [w.category for w in caught] == [CompilerMissingWarning]
    assert all(c.library_path is None and c.c_path.exists() for c in compiled)
    buffer, run = compiled[1].function.buffer()
    arg, res = np.array([1.0, -2.0]), np.zeros(2)
    buffer.set_arg(0, memoryview(arg))
    buffer.set_res(0, memoryview(res))
    run()
    np.testing.assert_array_equal(res, [3.0, -6.0])


def test_damaged_cached_library_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("damaged_probe", [x], [x + 1.0])
    stem = codegen.law_stem(f, codegen.generate_c(f))
    stem.with_suffix(".so").write_bytes(b"not a shared library")
    compiled = codegen.compile_function(f)
    assert compiled.library_path == stem.with_suffix(".so")
    assert float(compiled.function(np.array([1.0, 2.0]))[1]) == 3.0


def test_kernel_call_allocates_nothing():
    import tracemalloc

    kernel = get_law("pd-asmc").compile()
    kernel.theta[:] = kernel.theta_d[:] = [0.5, 0.5, 0.5]
    kernel()  # warm up
    tracemalloc.start()
    try:
        start, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for _ in range(200):
            kernel()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # The peak of traced (Python-heap) memory during the calls stays at the start: no temporary
    # arrays or argument objects per call. (A plain Function call with numpy arguments allocates
    # DM objects of several hundred bytes each time.)
    assert peak - start < 512  # the loop itself (range iterator, frame) accounts for ~100 B


def test_law_kernel_without_compiler_gives_the_same_torques(tmp_path, monkeypatch):
    from delta_cosim.control.laws import PDASMC

    compiled_kernel = get_law("pd-asmc").compile()
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler-delta-cosim")
    monkeypatch.setattr(codegen, "_warned_fallback", False)
    with pytest.warns(CompilerMissingWarning, match="CasADi Functions"):
        fallback_kernel = PDASMC().compile()  # a fresh law object: nothing cached in this process
    assert fallback_kernel.library_path is None and fallback_kernel.c_path.exists()
    states = workspace_states(GEOMETRY, 5, 0, seed=8)
    for k in range(5):
        for kernel in (compiled_kernel, fallback_kernel):
            _load(kernel, states, k)
            kernel()
        np.testing.assert_allclose(fallback_kernel.tau, compiled_kernel.tau, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fallback_kernel.S, compiled_kernel.S, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["pid", "ismc"])
def test_a_kernel_loaded_with_a_runs_settings_is_a_kernel_compiled_for_them(name):
    # A pooled kernel is re-pointed for the next run by one write of its state, gains, nominal model
    # and dt (LawKernel.load): it must then hold what a kernel compiled afresh holds, and compute
    # what that kernel computes.
    from delta_cosim.control.kernel import settings

    law, rng = get_law(name), np.random.default_rng(7)
    gains, payload = _random_gains(law, rng), NominalModel(GEOMETRY, payload=0.2)
    used = law.compile(dt=1e-3)
    states = workspace_states(GEOMETRY, 2, law.state_size, seed=4)
    _load(used, states, 1)
    used()  # outputs and state of another run left in its buffers
    start = rng.normal(size=law.state_size)
    used.load(settings(start, law.gain_vector(gains), law.nominal_vector(payload), 2e-3))
    fresh = law.compile(gains=gains, nominal=payload, dt=2e-3)
    fresh.state[:] = start
    for port in ("theta", "dtheta", "theta_d", "dtheta_d", "ddtheta_d", "state", "gains", "nominal", "dt",
                 "tau", "S", "state_next"):
        assert np.array_equal(getattr(used, port), getattr(fresh, port)), port
    _load(used, states, 0), _load(fresh, states, 0)
    used(), fresh()
    assert np.array_equal(used.tau, fresh.tau) and np.array_equal(used.state_next, fresh.state_next)
