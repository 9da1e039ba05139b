"""Train a stable-baselines3 agent on RehabCircle-v0 from a YAML config.

Trains on the `train` patients, evaluates periodically on `validation`, normalises
observations, writes checkpoints, TensorBoard logs and the final model with its
normalisation statistics to --out (default models/<name>). --resume continues from the
latest checkpoint after an interruption.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rehab_gym.cli.common import emit_json, table

NAME = "train"
HELP = "train an SB3 agent (PPO, SAC, ...) from configs/<name>.yaml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, required=True, metavar="YAML")
    p.add_argument("--out", type=Path, metavar="DIR", help="default: models/<config name>")
    p.add_argument("--timesteps", type=int, metavar="N", help="override total_timesteps")
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    import shutil

    from rehab_gym.agents.config import TrainConfig
    from rehab_gym.agents.train import train

    cfg = TrainConfig.load(args.config)
    if args.timesteps is not None:
        if args.timesteps < 1:
            raise ValueError(f"--timesteps must be positive, got {args.timesteps}")
        cfg.total_timesteps = args.timesteps
    out = args.out or Path("models") / cfg.name
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(args.config, out / "config.yaml")
    info = train(cfg, out, resume=args.resume, progress_bar=not args.no_progress)
    info["out"] = str(out)
    if args.json:
        emit_json(info)
    else:
        print(table([(k, str(v)) for k, v in info.items() if k != "versions"]))
    return 0
