"""Record a session as a video: the device, the arm, the circle coloured by effort.

The commanded circle is drawn as a ring of markers coloured from green (low observed
N_EMG) to red (half of MVC or more); the top line shows session time, N_EMG, the
ground-truth effort and the commanded radius. Rendering is offscreen (MUJOCO_GL=egl on
a machine without a display).

``--env`` picks the environment version, as ``rehab-gym compare`` does: every policy
``compare`` accepts for it can be recorded there (the v1 oracle is the centre of least
session effort for the seed, ``RehabCircle-v0``'s the least-effort steady circle). A
trained model must have been trained on that version.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rehab_gym.cli.common import (
    add_oracle_cache_argument,
    check_output_file,
    emit_json,
    make_parent_folder,
    positive_float,
    positive_int,
    seed,
    table,
)

NAME = "video"
HELP = "record a session with a policy to an .mp4 (or .gif)"

ENV_IDS = ("RehabCircle-v0", "RehabCircle-v1")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--env",
        default="RehabCircle-v0",
        choices=ENV_IDS,
        help="environment version (default: %(default)s)",
    )
    p.add_argument(
        "--policy",
        default="baseline",
        help="fixed, population, baseline, dwell, bo, esc, probe, oracle, or ALGO:MODEL.zip "
        "such as ppo:MODEL.zip, a model trained on the --env version (default: %(default)s)",
    )
    p.add_argument(
        "--patient",
        default="default",
        metavar="ID",
        help="default, test-NNN, train-NNN, ... (default: %(default)s)",
    )
    p.add_argument(
        "--session",
        type=positive_float,
        default=30.0,
        metavar="S",
        help="session length (s) (default: %(default)s)",
    )
    p.add_argument("--seed", type=seed, default=0, help="the session's seed (default: %(default)s)")
    p.add_argument(
        "--fps",
        type=positive_int,
        default=10,
        help="frames per second (one per decision) (default: %(default)s)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help=".mp4 or .gif")
    add_oracle_cache_argument(
        p,
        "with --policy oracle: the oracle circles kept between runs (default: the committed "
        "table; a missing patient or seed is computed and added)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _oracle_center(env_id: str, patient: Any, seed: int, session_s: float, cache: Any) -> Any:
    """The oracle's centre for ``patient``, as ``rehab-gym compare`` finds it on
    ``env_id`` (:func:`rehab_gym.agents.compare.compare`), from the table ``cache``."""
    from rehab_gym.agents.registry import oracle_centers, session_oracle_table

    if env_id == "RehabCircle-v1":
        oracles = session_oracle_table(
            [patient], [seed], cache, env_kwargs={"session_s": session_s}
        )
    else:
        oracles = oracle_centers([patient], cache)
    return oracles[patient.patient_id]["center_m"]


def _check_fits(policy: Any, env: Any, env_id: str, spec: str) -> None:
    """``ValueError`` (one line) unless the trained model ``policy`` plays in ``env``:
    its actions and observations must be those of ``env_id``."""
    from rehab_gym.agents.trained import TrainedPolicy

    if not isinstance(policy, TrainedPolicy):  # a hand-written policy: built for this env
        return
    model = policy.model
    hint = "was it trained on the other environment version?"
    want, got = tuple(env.action_space.shape), tuple(model.action_space.shape)
    if want != got:
        raise ValueError(
            f"--policy {spec}: the model decides actions of shape {got}, {env_id} takes "
            f"{want}; {hint}"
        )
    try:
        policy.frame_stack(int(env.observation_space.shape[0]))
    except ValueError as err:
        raise ValueError(f"--policy {spec} does not fit {env_id}: {err}; {hint}") from None


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from PIL import Image, ImageDraw

    from rehab_gym.agents.compare import make_env
    from rehab_gym.agents.registry import make_policy, parse_policies
    from rehab_gym.physiology.patient import get_patient

    check_output_file(args.out, "--out", (".mp4", ".gif"))
    if not args.policy.strip():
        raise ValueError("--policy is empty: name one policy (or leave it out)")
    (name,) = parse_policies(args.policy) if "," not in args.policy else (None,)
    if name is None:
        raise ValueError("--policy takes one policy")
    patient = get_patient(args.patient)
    oracle = None
    if name == "oracle":
        oracle = _oracle_center(args.env, patient, args.seed, args.session, args.oracle_cache)
    env = make_env(args.env, patient, {"session_s": args.session, "render_mode": "rgb_array"})
    try:
        policy = make_policy(name, env, oracle)
        _check_fits(policy, env, args.env, name)
        label = getattr(policy, "name", name)
        obs, _ = env.reset(seed=args.seed)
        suffix = args.out.suffix.lower()
        n_frames = getattr(env, "unwrapped", env).max_decisions
        if suffix == ".gif":  # encoded from every frame at once, in memory
            _check_gif_fits(n_frames, np.asarray(env.render()).nbytes, args.session)
        make_parent_folder(args.out)
        with _FrameSink(args.out, args.fps, n_frames) as sink:
            done, start = False, np.array([True])
            state = None
            while not done:
                action, state = policy.predict(obs, state, start, deterministic=True)
                start = np.array([False])
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                img = Image.fromarray(env.render())
                ImageDraw.Draw(img).text(
                    (8, 8),
                    f"{label}  t = {info['session_time_s']:5.1f} s  "
                    f"N_EMG {info['n_emg_mvc']:.2f} MVC  effort {info['effort_truth']:.3f}  "
                    f"r = {info['radius_m'] * 1e3:.0f} mm",
                    fill=(255, 255, 255),
                )
                sink.add(np.asarray(img))
    finally:
        env.close()
    frames = sink.count
    out = {
        "out": str(args.out),
        "env": args.env,
        "frames": frames,
        "policy": label,
        "patient": patient.patient_id,
        "duration_s": args.session,
    }
    if args.json:
        emit_json(out)
    else:
        print(table([(k, str(v)) for k, v in out.items()]))
    return 0


#: what a GIF's encoding holds in memory, in raw frames: the frames themselves, and
#: Pillow's copies of each while it converts and quantises them (measured: 150 frames of
#: 640x480 peaked at 4.3 times their size when they were also stacked, a copy this
#: writer no longer makes)
GIF_MEMORY_FACTOR = 4.0
#: the share of the machine's free memory a GIF's encoding may take
GIF_MEMORY_SHARE = 0.8


def _free_memory_bytes() -> int | None:
    """The memory this process may still take (``None`` where the OS does not say): the
    machine's available memory, or what its control group's limit leaves if less."""
    free = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    free = int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text())
        if limit != "max":
            left = max(int(limit) - used, 0)
            free = left if free is None else min(free, left)
    except (OSError, ValueError):
        pass
    return free


def _check_gif_fits(n_frames: int, frame_bytes: int, session_s: float) -> None:
    """Refuse, before any frame, a GIF whose encoding would not fit in memory: a GIF is
    encoded from all its frames at once (an .mp4 is written as the session plays)."""
    need = GIF_MEMORY_FACTOR * n_frames * frame_bytes
    free = _free_memory_bytes()
    if free is not None and need > GIF_MEMORY_SHARE * free:
        raise ValueError(
            f"a GIF of --session {session_s:g} s holds {n_frames} frames and needs about "
            f"{need / 2**30:.1f} GiB of memory to encode, and {free / 2**30:.1f} GiB is "
            "free: record an .mp4 (written as the session plays) or a shorter session"
        )


class _FrameSink:
    """Frames written to ``out`` as they come: an .mp4 is encoded on the fly to a
    temporary file beside ``out`` (memory stays flat whatever the session's length), a
    GIF's frames are kept in one array of the session's size and encoded at the end;
    either appears at ``out`` whole, and only if every frame was written (an error
    leaves no file, and an earlier ``out`` as it was, permissions included)."""

    def __init__(self, out: Path, fps: float, n_frames: int) -> None:
        self.out, self.fps, self.n_frames, self.count = out, fps, n_frames, 0
        self._frames: Any = None
        self._writer: Any = None
        self._place: Any = None

    def __enter__(self) -> _FrameSink:
        if self.out.suffix.lower() == ".mp4":
            import imageio.v2 as imageio

            from rehab_gym.io_utils import atomic_path

            self._place = atomic_path(self.out)
            tmp = self._place.__enter__()
            try:
                self._writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=self.fps)
            except BaseException:
                self._place.__exit__(*sys.exc_info())
                raise
        return self

    def add(self, frame: Any) -> None:
        if self._writer is not None:
            self._writer.append_data(frame)
        else:
            import numpy as np

            if self._frames is None:
                self._frames = np.empty((self.n_frames, *frame.shape), frame.dtype)
            self._frames[self.count] = frame
        self.count += 1

    def __exit__(self, kind: Any, value: Any, trace: Any) -> None:
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:
                if kind is None:  # an error already on its way is the one to see
                    self._place.__exit__(*sys.exc_info())
                    raise
            self._place.__exit__(kind, value, trace)
            return
        if kind is None and self.count:
            import imageio.v3 as iio

            from rehab_gym.io_utils import atomic_write_bytes

            timing = {"duration": 1000 / self.fps, "loop": 0}
            frames = self._frames[: self.count]
            atomic_write_bytes(self.out, iio.imwrite("<bytes>", frames, extension=".gif", **timing))
