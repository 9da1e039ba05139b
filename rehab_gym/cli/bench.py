"""Measure the simulator's speed: physics limit, environment overhead, vector envs (SB3's
``SubprocVecEnv`` and the batched one at N = 1, 2, 4, 8), a
reference environment, the characterisation and the EMG filter, and memory.

Each figure is the median of several repetitions with its min-max spread. Benchmarks
print numbers; they never fail on a timing.
"""

from __future__ import annotations

import argparse

from rehab_gym.cli.common import emit_json

NAME = "bench"
HELP = "benchmark the physics limit, the environment's overhead and the pipeline"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="short runs (a smoke check)")
    p.add_argument(
        "--profile",
        action="store_true",
        help="also profile env.step (cProfile) and print where its time goes",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _fmt(d: dict[str, float], unit: str, scale: float = 1.0, digits: int = 1) -> str:
    lo, mid, hi = (f"{d[k] * scale:,.{digits}f}" for k in ("min", "median", "max"))
    return f"{mid}{' ' + unit if unit else ''}  [{lo} .. {hi}]"


def run(args: argparse.Namespace) -> int:
    from rehab_gym.bench import run_all

    r = run_all(quick=args.quick, profile=args.profile)
    if args.json:
        emit_json(r)
        return 0
    ref = r["reference_reacher_v5"]
    rows = [
        (
            "physics limit (mj_step, device + arm)",
            _fmt(r["physics_limit"]["sim_s_per_wall_s"], "x real time"),
        ),
        ("environment (fixed circle)", _fmt(r["environment"]["sim_s_per_wall_s"], "x real time")),
        ("environment env.step calls", _fmt(r["environment"]["env_steps_per_s"], "/s")),
        ("overhead ratio (env / physics wall time)", _fmt(r["overhead_ratio"], "", 1.0, 2)),
        (
            "  the compiled intervals alone / physics",
            _fmt(r["overhead_compiled_ratio"], "", 1.0, 2),
        ),
        (
            "  the Python around them / physics",
            _fmt(r["overhead_python_ratio"], "", 1.0, 2),
        ),
        ("SubprocVecEnv, 2 workers", _fmt(r["vectorised"]["steps_per_s"], "steps/s")),
        ("one environment (batch reference)", _fmt(r["batched"]["one_env_steps_per_s"], "steps/s")),
        *(
            (
                f"batched vector env, N = {n} ({r['batched']['threads'][n]} threads)",
                _fmt(rate, "steps/s"),
            )
            for n, rate in r["batched"]["batched_steps_per_s"].items()
        ),
        (
            "batched_speedup_2 (N = 2 / one env)",
            _fmt(r["batched"]["batched_speedup_2"], "", 1.0, 2),
        ),
        (
            "  the machine's ceiling: bare physics, 2 threads",
            _fmt(r["batched"]["physics_two_threads_speedup"], "", 1.0, 2),
        ),
        (
            "  bare physics, slowest core / fastest core",
            "cores not choosable here"
            if r["batched"]["slowest_core_speed"] is None
            else _fmt(r["batched"]["slowest_core_speed"], "", 1.0, 2),
        ),
        (
            f"per-env cost, N = 8 / (one env / {r['batched']['cores']} cores)",
            _fmt(r["batched"]["per_env_cost_ratio_8"], "", 1.0, 2),
        ),
        (
            "reference: Reacher-v5 env.step",
            _fmt(ref["steps_per_s"], "/s") if "steps_per_s" in ref else ref["error"],
        ),
        (
            "characterisation (fit + critical points)",
            _fmt(r["characterisation"]["ms"], f"ms for {r['characterisation']['samples']} samples"),
        ),
        ("EMG filter, streaming", _fmt(r["emg_filter"]["streaming_samples_per_s"], "samples/s")),
        ("EMG filter, direct", _fmt(r["emg_filter"]["direct_samples_per_s"], "samples/s")),
        ("peak memory, one environment", f"{r['peak_memory_one_env_mb']:.0f} MB"),
    ]
    w = max(len(k) for k, _ in rows)
    print(
        f"median [min .. max] of {r['repeats']} runs, session {r['session_s']:g} s simulated;"
        f" physics limit and environment interleaved in {r['slice_s']:g} s slices"
    )
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    if "profile" in r:
        prof = r["profile"]
        print(f"\nwhere env.step's time goes (cProfile, {prof['env_steps']} steps, cumulative):")
        w = max(len(p["part"]) for p in prof["parts"])
        for p in prof["parts"]:
            print(f"{p['part']:<{w}}  {p['s']:7.3f} s  {100 * p['share']:5.1f} %")
    return 0
