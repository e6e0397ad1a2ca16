"""The vehicle model against docs/model.md section 2 and Fossen's explicit matrices."""
import numpy as np
import pyomo.environ as pe
import pytest
from conftest import CONFIGS
from scipy.integrate import solve_ivp

from auvplan.config.loader import builtin_vehicle, load_vehicle
from auvplan.model.vehicle import VehicleModel, rotation, skew

VEHICLES = {
    "paper": builtin_vehicle("paper-auv"),
    "survey": load_vehicle(CONFIGS / "survey_auv.yaml"),
    "octo": load_vehicle(CONFIGS / "octo_auv.yaml"),      # 8 thrusters: tau = B u
}


@pytest.fixture(params=sorted(VEHICLES))
def model(request):
    return VehicleModel(VEHICLES[request.param])


def random_states(rng, k):
    chi = rng.uniform(-1, 1, size=(k, 12))
    chi[:, 3:6] *= np.pi / 2.2       # angles away from theta = +-pi/2
    return chi


def test_mass_matrix_spd(model):
    M = model.M
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0
    np.testing.assert_allclose(model.Minv @ M, np.eye(6), atol=1e-12)


def test_coriolis_does_no_work(model):
    rng = np.random.default_rng(1)
    for nu in rng.normal(size=(50, 6)) * 2:
        c = np.array(model.coriolis(nu.tolist()))
        # nu^T C(nu) nu = 0, relative to the size of the terms
        assert abs(nu @ c) <= 1e-12 * np.abs(nu).max() * np.abs(c).max() * 6


def test_rotation_orthogonal():
    rng = np.random.default_rng(2)
    for phi, theta, psi in rng.uniform(-np.pi, np.pi, size=(50, 3)):
        R = np.array(rotation(phi, theta, psi))
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


def fossen_coriolis_matrix(vehicle, nu):
    """Fossen's explicit C(nu) = C_RB(nu) + C_A(nu) (1994, eqs. 2.102 and 2.116).

    Written independently of the Kirchhoff form used by the model.
    """
    m = vehicle.mass
    xg, yg, zg = vehicle.center_of_gravity
    u, v, w, p, q, r = nu
    I = vehicle.inertia
    Ix, Iy, Iz = I[0, 0], I[1, 1], I[2, 2]
    Ixy, Ixz, Iyz = -I[0, 1], -I[0, 2], -I[1, 2]
    C12 = np.array([
        [m * (yg * q + zg * r), -m * (xg * q - w), -m * (xg * r + v)],
        [-m * (yg * p + w), m * (zg * r + xg * p), -m * (yg * r - u)],
        [-m * (zg * p - v), -m * (zg * q + u), m * (xg * p + yg * q)],
    ])
    C22 = np.array([
        [0, -Iyz * q - Ixz * p + Iz * r, Iyz * r + Ixy * p - Iy * q],
        [Iyz * q + Ixz * p - Iz * r, 0, -Ixz * r - Ixy * q + Ix * p],
        [-Iyz * r - Ixy * p + Iy * q, Ixz * r + Ixy * q - Ix * p, 0],
    ])
    C_RB = np.block([[np.zeros((3, 3)), C12], [-C12.T, C22]])
    a = -np.diag(vehicle.added_mass) @ np.asarray(nu)    # M_A nu
    C_A = np.block([[np.zeros((3, 3)), -skew(a[:3])], [-skew(a[:3]), -skew(a[3:])]])
    return C_RB + C_A


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_coriolis_equals_fossen_matrix(name):
    vehicle = VEHICLES[name]
    model = VehicleModel(vehicle)
    rng = np.random.default_rng(3)
    for nu in rng.normal(size=(30, 6)):
        expected = fossen_coriolis_matrix(vehicle, nu) @ nu
        np.testing.assert_allclose(model.coriolis(nu.tolist()), expected, rtol=1e-12,
                                   atol=1e-12 * np.abs(expected).max())


def test_paper_coriolis_row_one():
    """Row 1 of C(nu) nu for the paper's vehicle (x_G = y_G = 0), written entry by entry:
    (m - Z_wdot) w q + [m (z_G p - v) + Y_vdot v] r (the coefficient of r named in the
    paper's explicit matrix).
    """
    vehicle = VEHICLES["paper"]
    m, zg = vehicle.mass, vehicle.center_of_gravity[2]
    Yvd, Zwd = vehicle.added_mass[1], vehicle.added_mass[2]
    rng = np.random.default_rng(4)
    for u, v, w, p, q, r in rng.normal(size=(20, 6)):
        row1 = (m * w - Zwd * w) * q + (m * (zg * p - v) + Yvd * v) * r
        assert VehicleModel(vehicle).coriolis([u, v, w, p, q, r])[0] == pytest.approx(
            row1, rel=1e-12, abs=1e-12)


def test_energy_never_increases_without_restoring_forces():
    """W = B and r_G = r_B (g = 0), no thrust: d/dt 1/2 nu^T M nu = -nu^T D(nu) nu <= 0."""
    import dataclasses

    base = VEHICLES["survey"]
    vehicle = dataclasses.replace(base, buoyancy=base.weight,
                                  center_of_buoyancy=base.center_of_gravity.copy())
    model = VehicleModel(vehicle)
    rng = np.random.default_rng(5)
    chi0 = np.concatenate([np.zeros(6), rng.normal(size=6)])
    sol = solve_ivp(lambda t, y: model.rhs_array(y, np.zeros(6)), (0, 5), chi0,
                    method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    assert sol.success
    t = np.linspace(0, 5, 2001)
    energy = model.kinetic_energy(sol.sol(t)[6:])
    assert energy[0] > 0.1
    # non-increasing up to the integration error (tolerance units of rtol * E0)
    assert np.all(np.diff(energy) <= 1e-9 * energy[0])
    assert energy[-1] < 0.5 * energy[0]


def test_symbolic_and_numeric_agree(model):
    """numpy (scalar and vectorised), Pyomo and CasADi evaluations of chi_dot."""
    rng = np.random.default_rng(6)
    chis = random_states(rng, 20)
    n = model.n_controls
    taus = rng.uniform(-10, 10, size=(20, n))
    pm = pe.ConcreteModel()
    pm.chi = pe.Var(range(12))
    pm.tau = pe.Var(range(n))
    expr = model.rhs([pm.chi[i] for i in range(12)], [pm.tau[i] for i in range(n)])
    F = model.casadi_rhs()
    vectorised = model.rhs_array(chis.T, taus.T)
    for k, (chi, tau) in enumerate(zip(chis, taus)):
        ref = model.rhs_array(chi, tau)
        for i in range(12):
            pm.chi[i].value = chi[i]
        for j in range(n):
            pm.tau[j].value = tau[j]
        scale = np.abs(ref).max()
        np.testing.assert_allclose([pe.value(e) for e in expr], ref, rtol=0,
                                   atol=1e-12 * scale)
        np.testing.assert_allclose(np.array(F(chi, tau, model.parameters)).ravel(), ref,
                                   rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(vectorised[:, k], ref, rtol=0, atol=1e-12 * scale)


def test_control_enters_through_G(model):
    rng = np.random.default_rng(7)
    chi = random_states(rng, 1)[0]
    tau = rng.normal(size=model.n_controls)
    lhs = model.rhs_array(chi, tau) - model.rhs_array(chi, np.zeros(model.n_controls))
    np.testing.assert_allclose(lhs, model.G @ tau, atol=1e-12)
    np.testing.assert_allclose(model.G[6:], model.Minv @ model.B, atol=1e-15)


def test_restoring_at_rest_is_net_buoyancy():
    """Level and at rest, g = (0, 0, -(W - B), 0, 0, 0): the paper AUV rises (z down)."""
    vehicle = VEHICLES["paper"]
    g = VehicleModel(vehicle).restoring([0.0] * 6)
    np.testing.assert_allclose(g, [0, 0, vehicle.buoyancy - vehicle.weight, 0, 0, 0],
                               atol=1e-12)
    assert vehicle.buoyancy - vehicle.weight == pytest.approx(38.0)
