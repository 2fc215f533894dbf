"""The runner-ice laws (``model.laws.runner_law_nb``): the thesis constants, the blade
law's load and speed scaling and its derivatives, the law on a straight incline against the
1D ODE, the energy balance under it, and the scene field."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.model.laws import FORCE_BLEND, runner_law_nb
from skeleton_exudyn.model.layout import Prm
from skeleton_exudyn.model.sled import param_vector
from skeleton_exudyn.run.scene import scene_from_dict
from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper
from tests.support.stepping import run
from tests.support.trough import trough_surface

EXPONENTS = {
    "runner_law": "blade",
    "mu_load_exponent": 0.4,
    "mu_speed_exponent": 0.3,
    "lateral_load_exponent": 0.25,
    "lateral_speed_exponent": 0.2,
}


def prm(**fields) -> np.ndarray:
    return param_vector(SledParams(**fields), 2.8e5, 2000.0)


def test_thesis_law_is_the_constants() -> None:
    p = prm(runner_law="thesis", mu_front=0.004, mu_rear=0.012, cs_front=2.5, cs_rear=3.0)
    for k, (mu0, cs0) in enumerate([(0.004, 2.5), (0.004, 2.5), (0.012, 3.0), (0.012, 3.0)]):
        for n, v in ((10.0, 3.0), (3000.0, 35.0)):
            assert runner_law_nb(p, k, n, v, 0.1) == (mu0, 0.0, 0.0, cs0, 0.0, 1.0)


def test_blade_law_at_its_references_is_mu_ref_and_c_ref() -> None:
    sp = SledParams(**EXPONENTS)
    p = param_vector(sp, 2.8e5, 2000.0)
    n_ref = 0.25 * sp.mass * G
    assert p[Prm.N_REF] == pytest.approx(n_ref)
    # the speed includes V_EPS: at v_ref - tiny the scale is 1 to 1e-4
    mu, _, _, cs, _, bound = runner_law_nb(p, 0, n_ref, sp.law_speed_ref, 0.0)
    assert bound == sp.blade_lateral_saturation
    assert mu == pytest.approx(sp.mu_front, rel=1e-4)
    assert cs == pytest.approx(sp.blade_cs_front, rel=1e-4)
    cs_r = runner_law_nb(p, 3, n_ref, sp.law_speed_ref, 0.0)[3]
    assert cs_r == pytest.approx(sp.blade_cs_rear, rel=1e-4)


def test_blade_law_scales_with_load_and_speed() -> None:
    sp = SledParams(**EXPONENTS)
    p = param_vector(sp, 2.8e5, 2000.0)
    n_ref = 0.25 * sp.mass * G
    n, v = 3.0 * n_ref, 30.0
    mu, _, _, cs, _, _ = runner_law_nb(p, 2, n, v, 0.0)
    load = (n + FORCE_BLEND) / (n_ref + FORCE_BLEND)
    speed = np.hypot(v, p[Prm.V_EPS]) / sp.law_speed_ref
    assert mu == pytest.approx(sp.mu_rear * load**-0.4 * speed**0.3, rel=1e-12)
    assert cs == pytest.approx(sp.blade_cs_rear * load**-0.25 * speed**-0.2, rel=1e-12)
    # three times the load, six times the speed: friction coefficient down by the load,
    # up by the speed; the lateral coefficient down by both
    assert cs < sp.blade_cs_rear


@pytest.mark.parametrize("n, vlong, vlat", [(300.0, 20.0, 0.3), (50.0, 2.0, -0.1)])
def test_blade_law_derivatives_against_finite_differences(n, vlong, vlat) -> None:
    p = prm(**EXPONENTS)
    mu, mu_n, mu_v, cs, cs_n, _ = runner_law_nb(p, 1, n, vlong, vlat)
    h = 1e-4 * n
    up, dn = runner_law_nb(p, 1, n + h, vlong, vlat), runner_law_nb(p, 1, n - h, vlong, vlat)
    assert mu_n == pytest.approx(n * (up[0] - dn[0]) / (2 * h), rel=1e-6)
    assert cs_n == pytest.approx(n * (up[3] - dn[3]) / (2 * h), rel=1e-6)
    hv = 1e-5
    vu, vd = runner_law_nb(p, 1, n, vlong + hv, vlat), runner_law_nb(p, 1, n, vlong - hv, vlat)
    assert mu_v == pytest.approx((vu[0] - vd[0]) / (2 * hv), rel=1e-6)


def test_speed_dependent_friction_on_the_incline_follows_the_1d_ode() -> None:
    """Blade law with mu ~ v^0.3 on the 10 % straight: m dv/dt = m g (sin - mu(v) cos) - k v^2
    within 0.5 % over 10 s (no lateral slip, load m g cos / 4 per end)."""
    slope, e_v = 0.1, 0.3
    sp = SledParams(runner_law="blade", mu_speed_exponent=e_v, air_density_decay=0.0)
    st = ExudynStepper(trough_surface(slope), sp, StartSpec(station=35.0, speed=11.0), SolverSpec())
    r = run(st, 1000)
    th = np.arctan(slope)
    k = 0.5 * sp.air_density * sp.cd * sp.area

    def rhs(t, y):
        mu = sp.mu_front * (abs(y[0]) / sp.law_speed_ref) ** e_v
        return [G * (np.sin(th) - mu * np.cos(th)) - k / sp.mass * y[0] ** 2]

    sol = solve_ivp(rhs, (0.0, r["t"][-1]), [11.0], t_eval=r["t"], rtol=1e-10, atol=1e-10)
    v = np.linalg.norm(r["vel"], axis=1)
    assert np.max(np.abs(v - sol.y[0]) / sol.y[0]) < 5e-3
    # and not the constant-mu answer: the speed term is visible
    const = solve_ivp(
        lambda t, y: [G * (np.sin(th) - sp.mu_front * np.cos(th)) - k / sp.mass * y[0] ** 2],
        (0.0, r["t"][-1]),
        [11.0],
        rtol=1e-10,
    )
    assert abs(const.y[0, -1] - v[-1]) > 10 * abs(sol.y[0, -1] - v[-1])


def test_runner_law_scene_field() -> None:
    base = {"scene": {"name": "x", "track": "straight_incline"}}
    sc = scene_from_dict({**base, "sled": {"runner_law": "thesis"}}, "x.toml")
    assert sc.params.runner_law == "thesis"
    assert scene_from_dict({**base, "sled": {}}, "x.toml").params.runner_law == "thesis"
    assert scene_from_dict({**base, "sled": {"preset": "thesis"}}, "x.toml").params.runner_law == (
        "thesis"
    )
    with pytest.raises(SceneError, match="sled.runner_law"):
        scene_from_dict({**base, "sled": {"runner_law": "magic"}}, "x.toml")
    with pytest.raises(SceneError, match="sled.mu_load_exponent"):
        scene_from_dict({**base, "sled": {"mu_load_exponent": 3.0}}, "x.toml")
