"""Run the environment for many steps with random actions and report memory over time.

A long-run check (not part of the tests): sessions end and restart as usual, patients
are drawn from the chosen set, and the resident memory is sampled at the start, every
tenth of the run and at the end. Flat memory means nothing accumulates per step.
"""

from __future__ import annotations

import argparse

from rehab_gym.cli.common import emit_json, positive_int, seed, table

NAME = "soak"
HELP = "run the environment for N steps and report memory at the start and end"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--steps", type=positive_int, default=1_000_000,
        help="env steps, a whole number (default: %(default)s)",
    )  # fmt: skip
    p.add_argument("--patients", default="train")
    p.add_argument("--session", type=float, default=60.0, metavar="S")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    import time

    import numpy as np
    import psutil

    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

    if args.steps < 1:
        raise ValueError(f"--steps must be positive, got {args.steps}")
    proc = psutil.Process()
    env = RehabCircleEnv(patients=args.patients, session_s=args.session)
    rng = np.random.default_rng(args.seed)
    env.reset(seed=args.seed)
    samples = [(0, proc.memory_info().rss / 2**20)]
    start, episodes, every = time.time(), 1, max(1, args.steps // 10)
    for k in range(1, args.steps + 1):
        action = rng.uniform(-1.2, 1.2, 4).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        if not (np.all(np.isfinite(obs)) and np.isfinite(reward)):
            raise RuntimeError(f"non-finite observation or reward at step {k}")
        if terminated or truncated:
            env.reset()
            episodes += 1
        if k % every == 0 or k == args.steps:
            samples.append((k, proc.memory_info().rss / 2**20))
    out = {
        "steps": args.steps,
        "episodes": episodes,
        "wall_s": time.time() - start,
        "rss_start_mb": samples[0][1],
        "rss_after_first_tenth_mb": samples[1][1] if len(samples) > 1 else samples[0][1],
        "rss_end_mb": samples[-1][1],
        "rss_samples_mb": [{"step": s, "rss_mb": m} for s, m in samples],
    }
    if args.json:
        emit_json(out)
    else:
        print(
            table(
                [
                    (k, f"{v:.1f}" if isinstance(v, float) else str(v))
                    for k, v in out.items()
                    if k != "rss_samples_mb"
                ]
                + [("rss by tenth (MB)", " ".join(f"{m:.0f}" for _, m in samples))]
            )
        )
    return 0
