"""The centres a session has visited and the N_EMG measured at each: a memory for a
memoryless policy.

An MLP policy sees one observation at a time: the interval's N_EMG and the session's
running mean. It cannot compare two places it has been. :class:`VisitMemory` keeps,
for each session, a tally over a grid of cells of the centre region: how many
decisions ended with the commanded centre in each cell, and the mean N_EMG/MVC of
those decisions. :meth:`VisitMemory.summary` hands that back as observation entries
(:func:`summary_fields` names them):

* ``visits_<i><j><k>``: the cell's share of the session's decisions so far (0 to 1);
* ``n_emg_rel_<i><j><k>``: the cell's mean N_EMG/MVC less the session's mean over all
  its decisions so far (0 for a cell not visited): negative where this patient's
  N_EMG was below its own session mean;
* ``best_x``, ``best_y``, ``best_z``, ``best_n_emg_rel``: the centre of the cell of
  lowest mean N_EMG among those visited for at least ``min_visits`` decisions, in the
  observation's normalised coordinates, and that cell's ``n_emg_rel`` (all 0 until a
  cell has been visited that long).

Cell ``(i, j, k)`` spans the i-th of ``cells[0]`` equal parts of the normalised centre
x in [-1, 1], and so on for y and z; a centre on a boundary goes to the upper cell,
one at +1 to the last. An observation at session time 0 (a reset's) adds nothing;
every later one adds its interval's N_EMG to the cell of the commanded centre it
reports. The memory reads only what the observation holds (the commanded centre, the
interval's N_EMG and the session time, by their ``obs_fields`` names), so it works
for ``RehabCircle-v0`` and ``-v1``, with or without sensor faults.

:class:`VisitSummaryObservation` is the Gymnasium wrapper for one environment;
``rehab_gym.agents.vec_env.VecVisitSummary`` is the stable-baselines3 one for a
vector env (training), and a trained agent's ``predict`` rebuilds the same entries
from plain observations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

#: the default grid over the centre region (x, y, z)
CELLS = (3, 3, 3)
#: decisions a cell needs before it can be the best one
MIN_VISITS = 5
#: the observation entries the memory reads, by name
READS = ("center_x", "center_y", "center_z", "n_emg", "time")

__all__ = ["CELLS", "MIN_VISITS", "VisitMemory", "VisitSummaryObservation", "summary_fields"]


def check_cells(cells: Any) -> tuple[int, int, int]:
    """``cells`` as three positive ints, or ``ValueError`` saying what was wrong."""
    try:
        values = tuple(cells)
    except TypeError:
        raise ValueError(
            f"cells must be three positive integers (x, y, z), got {cells!r}"
        ) from None
    if len(values) != 3 or not all(
        isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1 for v in values
    ):
        raise ValueError(f"cells must be three positive integers (x, y, z), got {cells!r}")
    return (int(values[0]), int(values[1]), int(values[2]))


def summary_fields(cells: Sequence[int] = CELLS) -> tuple[str, ...]:
    """The names of the summary's entries, in order (the module docstring)."""
    cx, cy, cz = check_cells(cells)
    names = [f"{i}{j}{k}" for i in range(cx) for j in range(cy) for k in range(cz)]
    return (
        *(f"visits_{n}" for n in names),
        *(f"n_emg_rel_{n}" for n in names),
        "best_x", "best_y", "best_z", "best_n_emg_rel",
    )  # fmt: skip


class VisitMemory:
    """Per-session tallies of the centres visited and their N_EMG, for ``n_envs`` sessions.

    Args:
        obs_fields: the environment's ``obs_fields`` (``(name, scale)`` pairs).
        n_envs: how many sessions side by side (rows of the observations).
        cells: the grid over the normalised centre region (x, y, z).
        min_visits: decisions a cell needs before it can be the best one.
    """

    def __init__(
        self,
        obs_fields: Sequence[tuple[str, float]],
        n_envs: int = 1,
        cells: Sequence[int] = CELLS,
        min_visits: int = MIN_VISITS,
    ) -> None:
        names = [name for name, _ in obs_fields]
        missing = [name for name in READS if name not in names]
        if missing:
            raise ValueError(
                f"the visit summary reads the observation entries {', '.join(READS)}; "
                f"these observations lack {', '.join(missing)}"
            )
        if not isinstance(n_envs, int) or isinstance(n_envs, bool) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
        if not isinstance(min_visits, int) or isinstance(min_visits, bool) or min_visits < 1:
            raise ValueError(f"min_visits must be a positive integer, got {min_visits!r}")
        self.cells = check_cells(cells)
        self.min_visits = min_visits
        self.obs_dim = len(names)
        self._center = [names.index(f"center_{axis}") for axis in "xyz"]
        self._n_emg = names.index("n_emg")
        self._time = names.index("time")
        self.n_cells = math.prod(self.cells)
        #: the centre of every cell in normalised coordinates, (n_cells, 3), in C order
        axes = [-1.0 + (2.0 * np.arange(c) + 1.0) / c for c in self.cells]
        grid = np.meshgrid(*axes, indexing="ij")
        self.cell_centers = np.stack([g.ravel() for g in grid], axis=1)
        self.counts = np.zeros((n_envs, self.n_cells))
        self.sums = np.zeros((n_envs, self.n_cells))

    @property
    def n_envs(self) -> int:
        return int(self.counts.shape[0])

    @property
    def size(self) -> int:
        """How many entries the summary adds to an observation."""
        return 2 * self.n_cells + 4

    def reset(self, index: int | None = None) -> None:
        """Forget session ``index`` (every session without it)."""
        rows = slice(None) if index is None else index
        self.counts[rows] = 0.0
        self.sums[rows] = 0.0

    def cell_of(self, center: Any) -> NDArray[np.intp]:
        """The flat cell index of normalised centres (..., 3)."""
        c = np.asarray(center, dtype=float)
        n = np.asarray(self.cells)
        idx = np.clip(np.floor((c + 1.0) / 2.0 * n), 0, n - 1).astype(np.intp)
        return np.ravel_multi_index(tuple(np.moveaxis(idx, -1, 0)), self.cells)

    def add(self, observations: Any) -> None:
        """Add each session's observation (rows, as many as sessions) to its tally; an
        observation at session time 0 adds nothing."""
        self._tally(self.counts, self.sums, self._rows(observations))

    def _tally(
        self, counts: NDArray[np.float64], sums: NDArray[np.float64], rows: NDArray[np.float64]
    ) -> None:
        """Add each row to its session's row of ``counts`` and ``sums``, in place."""
        cells = self.cell_of(rows[:, self._center])
        for i in np.flatnonzero(rows[:, self._time] > 0.0):
            counts[i, cells[i]] += 1.0
            sums[i, cells[i]] += rows[i, self._n_emg]

    def summary(self) -> NDArray[np.float32]:
        """The entries of :func:`summary_fields`, one row per session (float32)."""
        return self._summary(self.counts, self.sums)

    def _summary(
        self, counts: NDArray[np.float64], sums: NDArray[np.float64]
    ) -> NDArray[np.float32]:
        # a sum is 0 wherever its count is, so a floor of 1 on each divisor makes an
        # unvisited cell's mean, and every share of an empty session, 0
        total = counts.sum(axis=1, keepdims=True)
        seen = counts > 0
        mean = sums / np.maximum(counts, 1.0)
        session = sums.sum(axis=1, keepdims=True) / np.maximum(total, 1.0)
        rel = np.where(seen, mean - session, 0.0)
        share = counts / np.maximum(total, 1.0)
        best = np.zeros((counts.shape[0], 4))
        eligible = counts >= self.min_visits
        for i in np.flatnonzero(eligible.any(axis=1)):
            j = int(np.argmin(np.where(eligible[i], rel[i], np.inf)))
            best[i, :3] = self.cell_centers[j]
            best[i, 3] = rel[i, j]
        return np.concatenate([share, rel, best], axis=1).astype(np.float32)

    def finish(self, index: int, observation: Any) -> NDArray[np.float32]:
        """Session ``index``'s last observation with its summary (as :meth:`observe`
        would give it); then the session is forgotten."""
        row = np.asarray(observation, dtype=float)
        if row.shape != (self.obs_dim,):
            raise ValueError(f"expected an observation of {self.obs_dim} entries, got {row.shape}")
        counts, sums = self.counts[index : index + 1].copy(), self.sums[index : index + 1].copy()
        self._tally(counts, sums, row[None])
        self.reset(index)
        return np.concatenate([row.astype(np.float32), self._summary(counts, sums)[0]])

    def observe(self, observations: Any) -> NDArray[np.float32]:
        """:meth:`add` the observations, then return them with the summary appended."""
        rows = self._rows(observations)
        self.add(rows)
        return np.concatenate([rows.astype(np.float32), self.summary()], axis=1)

    def _rows(self, observations: Any) -> NDArray[np.float64]:
        rows = np.asarray(observations, dtype=float)
        if rows.shape != (self.n_envs, self.obs_dim):
            raise ValueError(
                f"expected observations of shape ({self.n_envs}, {self.obs_dim}), got {rows.shape}"
            )
        return rows


def summary_space(space: gym.spaces.Box, size: int) -> gym.spaces.Box:
    """``space`` with ``size`` entries more, each in [-10, 10] (the env's own bound)."""
    low = np.concatenate([space.low, np.full(size, -10.0, np.float32)])
    high = np.concatenate([space.high, np.full(size, 10.0, np.float32)])
    return gym.spaces.Box(low, high, dtype=np.float32)


class VisitSummaryObservation(gym.ObservationWrapper):  # type: ignore[type-arg]
    """The observation with the session's visit summary appended (module docstring).

    ``env.obs_fields`` of the wrapped environment gains the summary's names.

    Args:
        env: a ``RehabCircle-v0`` or ``-v1`` environment (wrapped or not).
        cells: the grid over the centre region (x, y, z).
        min_visits: decisions a cell needs before it can be the best one.
    """

    def __init__(
        self, env: gym.Env, cells: Sequence[int] = CELLS, min_visits: int = MIN_VISITS
    ) -> None:
        super().__init__(env)
        fields = env.get_wrapper_attr("obs_fields")
        self.memory = VisitMemory(fields, 1, cells, min_visits)
        self.obs_fields = (*fields, *((name, 1.0) for name in summary_fields(self.memory.cells)))
        self.observation_space = summary_space(env.observation_space, self.memory.size)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.memory.reset()
        return super().reset(**kwargs)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        return self.memory.observe(np.asarray(observation)[None])[0]
