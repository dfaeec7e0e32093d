"""The co-simulation master against real plant FMUs: tracking, hold, swapping, incomplete runs."""
import json

import numpy as np
import pytest

from delta_cosim import DeltaGeometry, forward_kinematics
from delta_cosim.cosim import run, simulate
from delta_cosim.cosim.setup import prepare

from cosim_helpers import FOREIGN_PORTS, build_foreign_fmu, scenario_for


@pytest.fixture(scope="session")
def foreign_fmu(tmp_path_factory):
    return build_foreign_fmu(tmp_path_factory.mktemp("foreign"))


@pytest.fixture(scope="session")
def foreign(foreign_fmu):
    return scenario_for(foreign_fmu, FOREIGN_PORTS)


@pytest.fixture(scope="session")
def foreign_records(foreign):
    return {c.name: simulate(foreign, c.name) for c in foreign.controllers}


def reference_scales(scenario):
    """Joint jerk bound of the reference (rad/s³) and the nominal inertia's eigenvalue range (kg·m²)."""
    prep = prepare(scenario)
    prep.close()
    ref, n = prep.reference, prep.grid.n_steps + 1
    jerk = np.abs(np.diff(ref.ddtheta[:n], axis=0)).max() / prep.grid.h
    eig = np.linalg.eigvalsh(prep.nominal.M(ref.theta[:n]))
    return jerk, eig.min(), eig.max(), prep.grid.h


def test_sliding_mode_laws_track_a_nominal_plant(foreign, foreign_records):
    # The foreign plant integrates exactly the controllers' nominal model, so the equivalent control
    # is exact and only the zero-order hold disturbs the surface: over one step θ̈d moves by
    # jerk·h while the plant's θ̈ does not, leaving a mean surface rate Kd·jerk·h/2.
    jerk, m_min, m_max, h = reference_scales(foreign)
    Kp, Kd, K, phi = 375.0, 7.5, 1.0, 1.0
    # PD-ASMC: inside the boundary layer the switching term pulls S back at Kd·K/(φ·M), so
    # |S| ≲ jerk·h·φ·M/(2K), and ė + (Kp/Kd)e = S/Kd gives |e| ≤ |S|/Kp. A factor 3 covers the
    # coupling between joints that the scalar estimate ignores.
    asmc_bound = 3 * jerk * h * phi * m_max / (2 * K * Kp)
    # PD-SMC: K·sign(S) held for a step moves S by up to Kd·K·h/M: the chattering band.
    smc_bound = Kd * K * h / (m_min * Kp)
    asmc, smc = foreign_records["PD-ASMC"], foreign_records["PD-SMC"]
    assert asmc.complete and smc.complete
    assert np.abs(asmc.e).max() < asmc_bound
    assert np.abs(smc.e).max() < smc_bound
    assert asmc_bound < 1e-5 and smc_bound < 1e-2  # the bounds themselves are small on this path


def test_record_grid_signals_and_platform_position(foreign, foreign_records):
    rec = foreign_records["PD-ASMC"]
    n = len(rec.t)
    assert n == 301 and np.array_equal(rec.t, np.arange(n) * 0.001)  # t = n·h, not accumulated
    np.testing.assert_array_equal(rec.e, rec.theta_d - rec.theta)
    np.testing.assert_array_equal(rec.de, rec.dtheta_d - rec.dtheta)
    # The plant starts at θd(0) with the quintic's zero velocity.
    np.testing.assert_allclose(rec.theta[0], rec.theta_d[0], atol=1e-12)
    # This plant has no platform output: p is forward kinematics of the recorded joints.
    np.testing.assert_allclose(rec.p, forward_kinematics(DeltaGeometry.paper(), rec.theta), atol=1e-12)
    assert not foreign_records["PID"].has_surface and np.all(foreign_records["PID"].S == 0)
