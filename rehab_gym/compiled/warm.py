"""Compile the simulator's numba code for this machine, or load it: ``python -m
rehab_gym.compiled.warm`` (``make warm``; ``make test`` and ``make demo`` run it first).

numba caches the machine code next to the sources, so only the first use on a machine
compiles (30 to 50 s on a 2-core machine; :data:`~rehab_gym.compiled.cache.COMPILING_MESSAGE`
says so on stderr) and later processes load it in about 2 s. This runs one decision of
each environment version (and one with sensor faults, whose per-tick channel gains are
a second compiled form), one of a batch of two on two threads (the threads' turns at
Python, :mod:`rehab_gym.compiled.handover`) and one logged tick of a session, which reaches every
compiled function.
"""

from __future__ import annotations

import sys
import time


def main() -> int:
    start = time.perf_counter()
    import numpy as np

    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
    from rehab_gym.envs.vector import RehabCircleVectorEnv
    from rehab_gym.physiology.patient import get_patient
    from rehab_gym.session import CoupledSession, SessionLog
    from rehab_gym.trajectories import Circle

    for cls, faults in (
        (RehabCircleEnv, None),
        (RehabCircleV1Env, None),
        (RehabCircleV1Env, "mild"),
    ):
        env = cls(patients="default", session_s=0.2, faults=faults)
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, np.float32))
    batch = RehabCircleVectorEnv(
        2, env_class=RehabCircleEnv, threads=2, patients="default", session_s=0.2
    )
    batch.reset(seed=0)
    batch.step(np.zeros(batch.action_space.shape, np.float32))
    batch.close()
    session = CoupledSession(get_patient("default"), np.random.default_rng(0))
    circle = Circle(radius=0.05, omega=10.0)
    session.reset(circle(0.0).position)
    session.run(circle, 2, SessionLog())
    print(
        f"rehab_gym: the compiled simulator is ready ({time.perf_counter() - start:.1f} s)",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
