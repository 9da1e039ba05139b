"""Train a stable-baselines3 agent on RehabCircle-v0 or -v1 from a YAML config.

Trains on the `train` patients, evaluates periodically on `validation`, normalises
observations, writes checkpoints, TensorBoard logs and the final model with its
normalisation statistics to --out (default models/<name>). --resume continues from the
latest checkpoint after an interruption, with the run's own config. --seeds 0,1,2
trains once per seed into --out/seed_<s>, one after the other or, with --backend ray, as
Ray tasks.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rehab_gym.cli.common import check_output_folder, emit_json, seed_list, table

NAME = "train"
HELP = "train an SB3 agent (PPO, SAC, ...) from configs/<name>.yaml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, required=True, metavar="YAML")
    p.add_argument("--out", type=Path, metavar="DIR", help="default: models/<config name>")
    p.add_argument("--timesteps", type=int, metavar="N", help="override total_timesteps")
    p.add_argument(
        "--resume", action="store_true",
        help="continue from the latest checkpoint, with the run's own config (only "
        "--timesteps / total_timesteps and --vec-env may differ)",
    )  # fmt: skip
    p.add_argument(
        "--vec-env", choices=("batched", "subproc", "dummy"),
        help="override the config's vec_env: how the n_envs environments run",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--seeds", metavar="S,S,...",
        help="train once per seed (e.g. 0,1,2), each into --out/seed_<s>; overrides seed",
    )  # fmt: skip
    p.add_argument(
        "--backend", choices=("local", "ray"), default="local",
        help="with --seeds: one run after the other here (default) or each a Ray task "
        "(needs rehab_gym[ray])",
    )  # fmt: skip
    p.add_argument(
        "--address", default=None, metavar="ADDR",
        help="with --backend ray: the cluster to join (e.g. ray://head:10001 or auto); "
        "without it a local Ray on 127.0.0.1 is started and stopped",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    import shutil

    from rehab_gym.agents.config import TrainConfig
    from rehab_gym.agents.train import (
        check_algorithm_arguments,
        check_resume,
        seed_run,
        train,
        train_seeds,
    )

    seeds = _seeds(args.seeds)
    if args.backend == "ray" and seeds is None:
        raise ValueError("--backend ray runs the seeds of --seeds as Ray tasks; give --seeds")
    if args.address is not None and args.backend != "ray":
        raise ValueError("--address is only for --backend ray")
    if args.backend == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise ValueError("--backend ray needs Ray: pip install 'rehab_gym[ray]'")
    cfg = TrainConfig.load(args.config)
    if args.timesteps is not None:
        if args.timesteps < 1:
            raise ValueError(f"--timesteps must be positive, got {args.timesteps}")
        cfg.total_timesteps = args.timesteps
    if args.vec_env is not None:
        cfg.vec_env = args.vec_env
    check_algorithm_arguments(cfg)  # before anything is written
    out = args.out or Path("models") / cfg.name
    check_output_folder(out, "--out")
    if args.resume:  # before the config's copy replaces the run's own
        runs = [(cfg, out)] if seeds is None else [seed_run(cfg, out, s) for s in seeds]
        for run_cfg, folder in runs:
            check_resume(run_cfg, folder)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(args.config, out / "config.yaml")
    if seeds is None:
        info = train(
            cfg, out, resume=args.resume, progress_bar=not args.no_progress,
            verbose=0 if args.json else 1,
        )  # fmt: skip
        info["out"] = str(out)
        if args.json:
            emit_json(info)
        else:
            print(table([(k, str(v)) for k, v in info.items() if k != "versions"]))
        return 0
    runs = train_seeds(
        cfg, out, seeds, backend=args.backend, address=args.address, resume=args.resume
    )
    for seed, info in zip(seeds, runs, strict=True):
        info["out"] = str(seed_run(cfg, out, seed)[1])
    if args.json:
        emit_json({"backend": args.backend, "runs": runs})
    else:
        print(
            f"{'seed':>6}  {'decisions':>10}  {'wall (s)':>9}  {'best validation reward':>22}  out"
        )
        for info in runs:
            print(
                f"{info['seed']:>6}  {info['total_timesteps']:>10}  {info['wall_time_s']:>9.1f}  "
                f"{_reward(info['best_validation_reward']):>22}  {info['out']}"
            )
    return 0


def _reward(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _seeds(text: str | None) -> list[int] | None:
    """``--seeds``: distinct integers separated by commas (:func:`seed_list`)."""
    return None if text is None else seed_list(text)
