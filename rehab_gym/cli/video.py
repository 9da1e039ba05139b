"""Record a session as a video: the device, the arm, the circle coloured by effort.

The commanded circle is drawn as a ring of markers coloured from green (low observed
N_EMG) to red (half of MVC or more); the top line shows session time, N_EMG and the
ground-truth effort. Rendering is offscreen (MUJOCO_GL=egl on a machine without a
display).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rehab_gym.cli.common import emit_json, positive_float, positive_int, table

NAME = "video"
HELP = "record a session with a policy to an .mp4 (or .gif)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", default="baseline", help="fixed, baseline, oracle, ppo:MODEL.zip")
    p.add_argument("--patient", default="default", metavar="ID")
    p.add_argument("--session", type=positive_float, default=30.0, metavar="S")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--fps", type=positive_int, default=10, help="frames per second (one per decision)"
    )
    p.add_argument("--out", type=Path, required=True, metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    import imageio.v3 as iio
    import numpy as np
    from PIL import Image, ImageDraw

    from rehab_gym.agents.registry import (
        DEFAULT_ORACLE_CACHE,
        make_policy,
        oracle_centers,
        parse_policies,
    )
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
    from rehab_gym.io_utils import atomic_write_bytes
    from rehab_gym.physiology.patient import get_patient

    if args.out.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"--out {args.out}: use an .mp4 or .gif file name")
    (name,) = parse_policies(args.policy) if "," not in args.policy else (None,)
    if name is None:
        raise ValueError("--policy takes one policy")
    patient = get_patient(args.patient)
    oracle = None
    if name == "oracle":
        oracle = oracle_centers([patient], DEFAULT_ORACLE_CACHE)[patient.patient_id]["center_m"]
    env = RehabCircleEnv(patients=patient, session_s=args.session, render_mode="rgb_array")
    policy = make_policy(name, env.action_map, oracle)
    obs, _ = env.reset(seed=args.seed)
    frames, done, start = [], False, np.array([True])
    state = None
    while not done:
        action, state = policy.predict(obs, state, start, deterministic=True)
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        img = Image.fromarray(env.render())
        ImageDraw.Draw(img).text(
            (8, 8),
            f"{getattr(policy, 'name', name)}  t = {info['session_time_s']:5.1f} s  "
            f"N_EMG {info['n_emg_mvc']:.2f} MVC  effort {info['effort_truth']:.3f}  "
            f"r = {info['radius_m'] * 1e3:.0f} mm",
            fill=(255, 255, 255),
        )
        frames.append(np.asarray(img))
    env.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    suffix = args.out.suffix.lower()
    timing = {"fps": args.fps} if suffix == ".mp4" else {"duration": 1000 / args.fps, "loop": 0}
    encoded = iio.imwrite("<bytes>", np.stack(frames), extension=suffix, **timing)
    atomic_write_bytes(args.out, encoded)
    out = {
        "out": str(args.out),
        "frames": len(frames),
        "policy": getattr(policy, "name", name),
        "patient": patient.patient_id,
        "duration_s": args.session,
    }
    if args.json:
        emit_json(out)
    else:
        print(table([(k, str(v)) for k, v in out.items()]))
    return 0
