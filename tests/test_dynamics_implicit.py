"""The implicit step with image springs that the tracker drives (Sec. 3.3, 5).

Checked against the explicit force route of the paper (tests/reference_dynamics.py).
"""

import numpy as np
import pytest

from handtrack.dynamics import DynState, HandDynamics
from handtrack.model import N_DOF, HandModel
from reference_dynamics import DT, ExplicitDynamics, reference_config


def spring(target, q_lin, k):
    """Rows that pull every DOF to ``target``: H = k I, g = k (target - q_lin)."""
    return k * np.eye(N_DOF), k * (target - q_lin)


@pytest.fixture(scope="module")
def model():
    return HandModel.default()


def start(model):
    q = model.rest_pose(translation=(0, 40, 400), rotvec=(np.pi, 0, 0))
    q[6:] = np.clip(0.3, *model.dof_limits.T)
    return DynState.at_rest(q)


@pytest.mark.parametrize("mode", ["second", "first"])
def test_stiff_springs_reach_the_target(model, mode):
    dyn = HandDynamics(model, config=reference_config(mode=mode, contacts=False), dt=DT)
    s0 = start(model)
    target = s0.q.copy()
    target[:3] += [3.0, -2.0, 5.0]
    target[3:6] += [0.02, -0.03, 0.01]
    target[6:] = np.clip(target[6:] + 0.04, *model.dof_limits.T)
    k = 1e10  # h^2 k >> the hand's inertia (0.4 kg, ~500 kg mm^2): the image dominates
    H, g = spring(target, s0.q, k)
    out = dyn.implicit_step(s0, s0.q, H, g)
    # the step is then the Gauss-Newton step, on the manifold: the Lie-group
    # integration (a screw) is reconciled with the spring's linear coordinates
    np.testing.assert_allclose(out.q[:3], target[:3], atol=2e-3)  # mm
    np.testing.assert_allclose(out.q[3:], target[3:], atol=1e-5)  # rad


def test_zero_springs_are_the_free_step(model):
    dyn = HandDynamics(model, config=reference_config(mode="second", contacts=False), dt=DT)
    s0 = start(model)
    s0 = DynState(q=s0.q, qd=np.r_[30.0, -10.0, 5.0, 0.2, 0.0, -0.1, np.full(20, 0.5)])
    out = dyn.implicit_step(s0, s0.q, np.zeros((N_DOF, N_DOF)), np.zeros(N_DOF))
    ref = dyn.predict(s0)
    assert ref.n_steps == 1
    np.testing.assert_allclose(out.q, ref.q, atol=1e-9)


@pytest.mark.parametrize("mode", ["second", "first"])
def test_a_force_without_stiffness_is_the_explicit_step(model, mode):
    """H = 0: the implicit step is the explicit one under the constant force f_q = g,
    the joint-limit procedure of Sec. 5 included."""
    rng = np.random.default_rng(0)
    cfg = reference_config(mode=mode, force_gain=0.5)
    q = start(model).q
    q[6 + 6] = model.dof_limits[6, 1] - 0.01  # index PIP flexion, just below its limit
    qd = rng.normal(0, 0.3, N_DOF) if mode == "second" else np.zeros(N_DOF)
    s0 = DynState(q=q, qd=qd)
    f = np.r_[rng.normal(0, 50, 6), rng.normal(0, 300, 20)]
    f[6 + 6] = 5000.0  # pushes it onto the limit within the frame
    dyn = HandDynamics(model, config=cfg, dt=DT)
    out = dyn.implicit_step(s0, q, np.zeros((N_DOF, N_DOF)), f)
    ref = ExplicitDynamics(model, config=cfg, max_step_angle=np.inf).step(s0, f_q=f)
    assert out.locked[6] and out.q[6 + 6] == model.dof_limits[6, 1]
    np.testing.assert_array_equal(out.locked, ref.locked)
    np.testing.assert_allclose(out.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(out.qd, ref.qd, atol=1e-9 * (1 + np.abs(ref.qd).max()))


def test_a_target_past_a_limit_stops_at_the_limit(model):
    dyn = HandDynamics(model, config=reference_config(mode="second", contacts=False), dt=DT)
    s0 = start(model)
    j = 6 + 6  # index PIP flexion
    target = s0.q.copy()
    target[j] = model.dof_limits[j - 6, 1] + 0.4  # past the upper limit
    target[6 + 10] += 0.1  # middle PIP, free
    H, g = spring(target, s0.q, 1e7)
    out = dyn.implicit_step(s0, s0.q, H, g)
    assert out.q[j] == pytest.approx(model.dof_limits[j - 6, 1])  # Sec. 5: held at the limit
    assert out.locked[j - 6]
    assert out.q[6 + 10] == pytest.approx(target[6 + 10], abs=1e-3)  # others as unconstrained
    lo, hi = model.dof_limits.T
    assert np.all(out.q[6:] >= lo - 1e-12) and np.all(out.q[6:] <= hi + 1e-12)


def test_iterating_from_the_same_state_converges_to_the_implicit_solution(model):
    """Re-linearising at the last result (the tracker's inner loop) is a fixed point."""
    dyn = HandDynamics(model, config=reference_config(mode="second", contacts=False), dt=DT)
    s0 = start(model)
    target = s0.q + 0.01
    q = s0.q.copy()
    for _ in range(3):
        H, g = spring(target, q, 50.0)
        q = dyn.implicit_step(s0, q, H, g).q
    H, g = spring(target, q, 50.0)
    np.testing.assert_allclose(dyn.implicit_step(s0, q, H, g).q, q, atol=1e-9)
