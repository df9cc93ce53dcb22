"""Benchmark one dynamics step of the full hand (Sec. 5), on one core.

Run: ``python benchmarks/bench_dynamics.py [--repeat N]``. Prints the median time of
the two calls the tracker makes per frame, :meth:`HandDynamics.implicit_step` (the cue
rows as springs: here a generalized force ``g`` and a stiffness ``H``) and
:meth:`HandDynamics.predict`, with the joint-limit procedure, in a few situations, and a
breakdown of where the time of a step goes.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from handtrack.bench.machine import time_ms  # noqa: E402
from handtrack.dynamics import DynamicsConfig, DynState, HandDynamics  # noqa: E402
from handtrack.dynamics._kernels import limit_procedure  # noqa: E402
from handtrack.model import HandModel  # noqa: E402

#: s. One frame at 30 fps.
DT = 1.0 / 30.0
#: The physics the benchmark's forces are scaled for: a unit force gain and a 0.1 s
#: damping time (the tracker's defaults are 100 and 1 s).
PHYSICS = {"force_gain": 1.0, "damping_time": 0.1}
#: Spring stiffness of the benchmark's cue rows (per unit of each DOF, our coordinates):
#: soft enough that the force ``g`` moves the hand over the frame.
STIFFNESS = 1e3


def median_us(fn, repeat: int) -> float:
    return 1e3 * time_ms(fn, repeat, warmup=min(200, repeat))[0]


def scenarios(model: HandModel):
    """(name, config, state, g) of the benchmarked situations."""
    rng = np.random.default_rng(0)
    lo, hi = model.dof_limits.T
    q_mid = model.rest_pose()
    q_mid[6:] = lo + 0.3 * (hi - lo)  # no joint near a limit, fingers apart
    q_mid[[10, 14, 18, 22]] = [0.1, 0.0, -0.1, -0.2]  # spread the fingers
    f_small = np.zeros(26)
    f_small[6:] = rng.normal(0, 1.0, 20)
    mid = DynState(q_mid, np.zeros(26))

    # some joints at their limits, pushed outwards: the procedure fixes them
    q_lim = q_mid.copy()
    q_lim[6 + np.array([5, 9, 13, 17])] = lo[[5, 9, 13, 17]]  # the MCP flexions
    q_lim[6 + np.array([7, 11])] = hi[[7, 11]]  # two DIPs
    f_lim = f_small.copy()
    f_lim[6 + np.array([5, 9, 13, 17])] = -500.0
    f_lim[6 + np.array([7, 11])] = 200.0
    lim = DynState(q_lim, np.zeros(26))

    # index and middle pressed together (settled into contact first, see main)
    q_touch = q_mid.copy()
    q_touch[[11, 15]] = 0.2
    q_touch[[12, 16]] = 0.3
    f_touch = np.zeros(26)
    f_touch[[10, 14]] = [-1000.0, 1000.0]

    cfg = DynamicsConfig(**PHYSICS)
    rest = DynState.at_rest(model.rest_pose())
    return [
        ("free, no contact check", DynamicsConfig(contacts=False, **PHYSICS), mid, f_small),
        ("free, limits + contact check", cfg, mid, f_small),
        ("6 joints pushed onto limits", cfg, lim, f_lim),
        ("rest pose (4 PIPs at limit)", cfg, rest, f_small),
        ("fingers in contact", cfg, q_touch, f_touch),
        ("first-order mode, 6 at limits", DynamicsConfig(mode="first", **PHYSICS), lim, f_lim),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3000)
    args = ap.parse_args()
    model = HandModel.default()
    compiled = hasattr(limit_procedure, "py_func")  # False: numba missing or disabled
    print(f"pinocchio {pin.__version__}, numpy {np.__version__}, compiled kernels: {compiled}")
    print("one frame (dt = 1/30 s) of the full hand, median over --repeat calls, in us;")
    print("implicit_step from the state returned by the previous step (the tracking loop;")
    print("'fresh': a new DynState, its pose converted to pinocchio's first), predict chained;")
    print(f"the springs: stiffness H = {STIFFNESS:g} I on every DOF, force g\n")
    head = f"{'situation':34s} {'solves':>6s} {'fixed':>5s} {'contacts':>8s}"
    print(f"{head} {'implicit':>9s} {'fresh':>7s} {'predict':>8s}")
    H = STIFFNESS * np.eye(26)
    for name, cfg, state, g in scenarios(model):
        dyn = HandDynamics(model, config=cfg, dt=DT)
        if not isinstance(state, DynState):  # settle into contact first
            s = DynState(state, np.zeros(26))
            for _ in range(8):
                s = dyn.implicit_step(s, s.q, H, g)
            state = s
        chained = dyn.implicit_step(state, state.q, H, g)  # carries the pinocchio state
        fresh = DynState(state.q.copy(), state.qd.copy())
        q = chained.q
        us_chain = median_us(lambda: dyn.implicit_step(chained, q, H, g), args.repeat)  # noqa: B023
        us_fresh = median_us(lambda: dyn.implicit_step(fresh, q, H, g), args.repeat)  # noqa: B023
        us_pred = median_us(lambda: dyn.predict(chained), args.repeat)  # noqa: B023
        out = dyn.implicit_step(chained, q, H, g)
        print(
            f"{name:34s} {out.n_solves:6d} {int(out.locked.sum()):5d} "
            f"{len(out.contacts):8d} {us_chain:9.1f} {us_fresh:7.1f} {us_pred:8.1f}"
        )

    # where the time of a step goes: the pinocchio calls alone
    dyn = HandDynamics(model, config=DynamicsConfig(**PHYSICS), dt=DT)
    b = dyn._b
    qp = pin.neutral(b.hand.model)
    v = np.zeros(26)
    rows = [
        ("computeJointJacobians", lambda: pin.computeJointJacobians(b.hand.model, b.data, qp)),
        ("nonLinearEffects (RNEA)", lambda: pin.nonLinearEffects(b.hand.model, b.data, qp, v)),
        ("computeMinverse (M + h D)^-1", lambda: pin.computeMinverse(b.arm_model, b.arm_data, qp)),
        ("aba (not used by a step)", lambda: pin.aba(b.hand.model, b.data, qp, v, v)),
        ("integrate", lambda: pin.integrate(b.hand.model, qp, v)),
        ("15 link poses from data.oMi", lambda: [b.data.oMi[i].homogeneous for i in b.phal_ids]),
    ]
    print()
    print(f"{'pinocchio call':34s} {'median us':>10s}")
    for name, fn in rows:
        print(f"{name:34s} {median_us(fn, args.repeat):10.1f}")


if __name__ == "__main__":
    main()
