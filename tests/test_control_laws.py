"""Law registry, gain validation and the ``law`` CLI."""
import numpy as np
import pytest

from delta_cosim.cli import main
from delta_cosim.control import LawError, available_laws, get_law
from delta_cosim.errors import DeltaCosimError


def test_registry_and_contract_attributes():
    assert available_laws()[:3] == ["pid", "pd-smc", "pd-asmc"] and len(available_laws()) >= 4
    law = get_law("pd-asmc")
    assert law.has_surface and law.state_size == 0
    assert law.gain_names == ("Kp", "Kd", "K", "beta", "delta", "phi")
    assert law.default_gains()["beta"] == 4.0 and law.default_gains()["delta"] == 2.0
    assert list(law.function.name_in()) == ["theta", "dtheta", "theta_d", "dtheta_d", "ddtheta_d", "state",
                                            "gains", "nominal", "dt"]
    assert list(law.function.name_out()) == ["tau", "S", "state_next"]
    assert get_law("pid").state_size == 3 and not get_law("pid").has_surface


def test_unknown_law_lists_known_ones():
    with pytest.raises(DeltaCosimError, match="known laws: pid, pd-smc, pd-asmc"):
        get_law("lqr")


@pytest.mark.parametrize("gains, message", [
    ({"Kx": 1.0}, "no gain 'Kx'.*Kp, Kd, K"),
    ({"K": -1.0}, "gain 'K' = -1 is not allowed"),
    ({"Kp": float("nan")}, "gain 'Kp' = nan is not allowed"),
    ({"Kd": 0.0}, r"gain 'Kd' = 0 is not allowed; expected a finite number > 0"),
    ({"Kp": [1.0, 2.0]}, "one number or 3 numbers"),
])
def test_bad_gains_name_the_gain(gains, message):
    with pytest.raises(LawError, match=message):
        get_law("pd-smc").compile(gains=gains)


def test_gain_vector_per_joint_and_bad_nominal_and_dt():
    law = get_law("pid")
    vector = law.gain_vector({"Kp": [1.0, 2.0, 3.0]})
    np.testing.assert_array_equal(vector[:3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(vector[3:6], 6250.0)
    with pytest.raises(LawError, match="13 finite numbers"):
        law.compile(nominal=np.zeros(4))
    with pytest.raises(LawError, match="dt"):
        law.compile(dt=0.0)


def test_cli_list_show_verify(capsys):
    assert main(["law", "list"]) == 0
    assert "pd-asmc" in capsys.readouterr().out
    assert main(["law", "show", "pd-asmc"]) == 0
    text = capsys.readouterr().out
    for piece in ("theta_d", "rad/s²", "N·m", "sliding surface:", "dde*1", "tanh", "operation count", "generated C:"):
        assert piece in text
    assert main(["law", "show", "pid", "--c"]) == 0
    assert "casadi_real" in capsys.readouterr().out
    assert main(["law", "verify", "pd-smc", "--states", "40"]) == 0
    assert capsys.readouterr().out.strip().endswith("PASS")
    assert main(["law", "verify", "pd-smc", "--states", "40", "--gain", "K=0"]) == 1
    assert capsys.readouterr().out.strip().endswith("FAIL")


def test_cli_margins_writes_plot(tmp_path, capsys):
    assert main(["law", "margins", "pid", "--pose", "0.02", "0", "-0.3", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    bode = tmp_path / "pid_p0.020_0.000_-0.300_T1ms_bode.png"
    assert "phase margin" in text and f"figure: {bode}" in text and bode.exists()


def test_cli_errors_are_one_line(capsys):
    assert main(["law", "show", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "known laws" in err


def test_docs_example_law_is_pd_smc_with_a_saturated_switching_term():
    """The plugin law of docs/laws.md: τ = τc of PD-SMC (the same surface) + K·sat(S/φ)."""
    import pathlib
    import re

    text = (pathlib.Path(__file__).parents[1] / "docs" / "laws.md").read_text()
    block = re.search(r"<!-- example:my_laws.py -->\n```python\n(.*?)```", text, re.S).group(1)
    namespace = {}
    exec(block, namespace)  # noqa: S102 - our own documentation
    documented, smc = namespace["PDSat"](), get_law("pd-smc")
    rng = np.random.default_rng(4)
    theta_d = np.full(3, 0.5)  # a pose inside the workspace
    K, phi = 1.0, 2.0
    for _ in range(5):
        state = [theta_d + rng.normal(0, 0.01, 3), rng.normal(size=3), theta_d, rng.normal(size=3), rng.normal(size=3)]
        ours = documented.function(*state, [], documented.gain_vector({"K": K, "phi": phi}),
                                   documented.nominal_vector(), 1e-3)
        tau_c, S = smc.equivalent_function(*state, [], smc.gain_vector({"K": K}), smc.nominal_vector(), 1e-3)[:2]
        S = np.array(S).ravel()
        np.testing.assert_allclose(np.array(ours[1]).ravel(), S, rtol=1e-13)
        np.testing.assert_allclose(np.array(ours[0]).ravel(), np.array(tau_c).ravel() + K * np.clip(S / phi, -1, 1),
                                   rtol=1e-12, atol=1e-12)


def test_register_law_rejects_bad_or_taken_names():
    from delta_cosim.control import register_law
    from delta_cosim.control.laws import PDSMC

    with pytest.raises(LawError, match="clashes with the built-in law 'pd-smc'"):
        register_law(PDSMC())
    bad = PDSMC()
    bad.name = "My Law"
    with pytest.raises(LawError, match="lower-case"):
        register_law(bad)
