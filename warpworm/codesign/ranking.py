"""Rank the worm's muscles from what a study's successful agents made them do.

The score of muscle i for corner c is the mean force per unit cross-section that the corner's
successful agents had it produce while they reached the target::

    s[c, i] = mean over the successful agents a of corner c of
              mean over the successful episodes e among a's last N of F[a, e, i]

- F = A lambda [Pa] is the study's per-muscle ``force`` column (the force is F pi r_m^2; with
  one action per episode it is the activation A times the ceiling lambda of that episode), so a
  muscle scores high when it is driven hard, and higher still when adaptation has made it strong;
- an agent is *successful* for its corner when at least one of its last N episodes (default
  500) reached the target, n < d = 1 mm (``success_tier`` 2), without going unstable; only those
  successful episodes count, so the score says what a reaching policy does, not what it did while
  it was still searching;
- adaptive and non-adaptive agents both count (a study may hold either or both);
- a corner with no successful agent has **no ranking** (its scores are None, and the reason is
  recorded); a design for it is not built, and the overall ranking leaves it out.

The overall score averages each ranked corner's *share* of its force, so every corner weighs the
same whatever its force level::

    s[i] = mean over the ranked corners c of s[c, i] / sum_j s[c, j]

Muscles are ranked by descending score, ties by muscle index (so a muscle no successful agent
used ranks after every used one, in index order). Ties are common late in long runs: every muscle
held at A = 1 at the 2 lambda_0 cap scores 4000 Pa. Where a top k ends inside a tie, which of the
tied muscles it keeps is then arbitrary; :func:`top_k_membership` says so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..study.runner import result_parts

DEFAULT_LAST = 500
"""Episodes at the end of each agent's run that the score looks at."""


def top_k_membership(scores: np.ndarray, k: int) -> tuple[np.ndarray, tuple[int, int] | None]:
    """The probability of each muscle to be in the top ``k`` when ties are broken at random, and the
    tie at the k-th place as (muscles tied, of them in the top k), None if the k-th place is not
    inside a tie. Scores tie when they are equal, as in :meth:`MuscleRanking.order`."""
    scores = np.asarray(scores, dtype=float)
    if not 1 <= k <= scores.size:
        raise ValueError(f"k = {k} is outside 1..{scores.size} muscles")
    kth = np.sort(scores)[::-1][k - 1]
    tied = scores == kth
    above = scores > kth
    room = k - int(above.sum())
    p = above.astype(float)
    p[tied] = room / int(tied.sum())
    return p, ((int(tied.sum()), room) if room < int(tied.sum()) else None)


@dataclass
class CornerScore:
    """The score of every muscle for one corner, or why there is none."""

    corner: int
    agents: int
    """The study's agents for this corner."""
    successful_agents: list[int]
    """Global ids of the agents that reached the target in their last N episodes."""
    episodes: int
    """Successful episodes the score averages over (summed over the successful agents)."""
    scores: np.ndarray | None
    """``(M,)`` mean force A lambda [Pa] per muscle, None without a successful agent."""
    mean_activation: np.ndarray | None
    """``(M,)`` the mean activation A over the same episodes."""
    mean_ceiling: np.ndarray | None
    """``(M,)`` the mean ceiling lambda [Pa] over the same episodes."""
    reason: str = ""
    """Why there is no ranking ('' when there is one)."""

    @property
    def ranked(self) -> bool:
        return self.scores is not None


@dataclass
class MuscleRanking:
    """Per-corner and overall muscle scores of one study (see the module docstring)."""

    muscles: int
    last: int
    corners: dict[int, CornerScore]
    overall: np.ndarray | None
    """``(M,)`` mean share of the force over the ranked corners; None if no corner is ranked."""
    overall_corners: list[int] = field(default_factory=list)
    """The corners the overall score averages over."""
    lambda0: float = 2000.0

    def order(self, corner: int | None = None) -> np.ndarray:
        """Muscle indices, best first, for ``corner`` (None: overall). ValueError where there is
        no ranking."""
        s = self._scores(corner)
        return np.lexsort((np.arange(self.muscles), -s))

    def top(self, k: int, corner: int | None = None) -> list[int]:
        """The ``k`` best muscles for ``corner`` (None: overall), in index order."""
        return sorted(int(i) for i in self.order(corner)[:k])

    def _scores(self, corner: int | None) -> np.ndarray:
        if corner is None:
            if self.overall is None:
                raise ValueError("no corner of the study has a successful agent: there is no overall ranking")
            return self.overall
        if corner not in self.corners:
            raise ValueError(f"corner {corner} is not in the study (it has corners {sorted(self.corners)})")
        c = self.corners[corner]
        if c.scores is None:
            raise ValueError(f"corner {corner} has no ranking: {c.reason}")
        return c.scores

    def to_json(self) -> dict:
        def arr(a):
            return None if a is None else [float(x) for x in a]

        return dict(
            score="mean force A*lambda [Pa] over the successful episodes (n < 1 mm, stable) among the last "
            f"{self.last} episodes of each successful agent; overall: mean over the ranked corners of "
            "each corner's share of its summed score",
            muscles=self.muscles,
            last=self.last,
            lambda0=self.lambda0,
            overall=arr(self.overall),
            overall_corners=self.overall_corners,
            overall_order=None if self.overall is None else [int(i) for i in self.order()],
            corners={
                str(c): dict(
                    corner=c,
                    agents=s.agents,
                    successful_agents=s.successful_agents,
                    episodes=s.episodes,
                    scores=arr(s.scores),
                    mean_activation=arr(s.mean_activation),
                    mean_ceiling=arr(s.mean_ceiling),
                    reason=s.reason,
                    order=None if s.scores is None else [int(i) for i in self.order(c)],
                )
                for c, s in sorted(self.corners.items())
            },
        )


def read_study_tail(study_dir: str | Path, last: int = DEFAULT_LAST) -> dict:
    """The last ``last`` episodes of every agent of a study: its agent table (``study.json``) and,
    per row, agent, corner, adaptive, episode, success_tier, unstable and the per-muscle A,
    lambda and force ``(rows, M)`` (float64)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    study_dir = Path(study_dir)
    info_path = study_dir / "study.json"
    if not info_path.exists():
        raise FileNotFoundError(
            f"{study_dir}: not a warpworm study (no study.json); give a folder written by warpworm study --out"
        )
    info = json.loads(info_path.read_text())
    parts = result_parts(study_dir)
    if not parts:
        raise FileNotFoundError(
            f"{study_dir}: the study has written no results yet (no results/part-*.parquet); "
            "its per-episode results are needed, not only its figures"
        )
    scalars = ["agent", "corner", "adaptive", "episode", "success_tier", "unstable"]
    muscles = ["A", "lambda", "force"]
    for p in parts:
        missing = [c for c in scalars + muscles if c not in pq.read_schema(p).names]
        if missing:
            raise ValueError(f"{p}: not a study result part (no column {', '.join(missing)})")
    # first pass: where each agent's episodes end; second: only the rows of its last ``last``
    ids = [pq.read_table(p, columns=["agent", "episode"]) for p in parts]
    agent_all = np.concatenate([t.column("agent").to_numpy() for t in ids])
    episode_all = np.concatenate([t.column("episode").to_numpy() for t in ids])
    end = np.zeros(int(agent_all.max()) + 1, dtype=np.int64)
    np.maximum.at(end, agent_all, episode_all + 1)
    tables = []
    for p, t in zip(parts, ids):
        keep = t.column("episode").to_numpy() >= end[t.column("agent").to_numpy()] - last
        if keep.any():
            tables.append(pq.read_table(p, columns=scalars + muscles).filter(pa.array(keep)))
    table = pa.concat_tables(tables)
    out = dict(agents=info.get("agents", []), config=info.get("config", {}), episodes_per_agent=end)
    for k in scalars:
        out[k] = table.column(k).to_numpy(zero_copy_only=False)
    for k in muscles:
        col = table.column(k).combine_chunks()
        width = col.type.list_size
        out[k] = pc.list_flatten(col).to_numpy(zero_copy_only=False).reshape(-1, width).astype(np.float64)
    out["muscles"] = out["force"].shape[1]
    return out


def rank_muscles(
    study_dir: str | Path | dict,
    *,
    last: int = DEFAULT_LAST,
    corners: list[int] | None = None,
    lambda0: float | None = None,
) -> MuscleRanking:
    """Score and rank the muscles of a study (a study folder, or :func:`read_study_tail`'s dict)
    for each of its corners (or ``corners``) and over them; see the module docstring."""
    if not isinstance(last, (int, np.integer)) or last < 1:
        raise ValueError(f"last must be a number of episodes >= 1, got {last!r}")
    data = study_dir if isinstance(study_dir, dict) else read_study_tail(study_dir, last)
    if lambda0 is None:
        from ..worm import LatticeWormConfig

        lambda0 = LatticeWormConfig.from_toml().force_ceiling
    M = data["muscles"]
    study_corners = sorted({int(a["corner"]) for a in data["agents"]})
    corners = study_corners if corners is None else list(corners)
    for c in corners:
        if c not in study_corners:
            raise ValueError(f"corner {c} is not in the study (it has corners {study_corners})")
    agent, tier, unstable = data["agent"], data["success_tier"], data["unstable"].astype(bool)
    good = (tier == 2) & ~unstable
    per_corner = {}
    for c in corners:
        ids = [int(a["agent"]) for a in data["agents"] if int(a["corner"]) == c]
        succ = [i for i in ids if np.any(good & (agent == i))]
        if not succ:
            per_corner[c] = CornerScore(
                c,
                len(ids),
                [],
                0,
                None,
                None,
                None,
                reason=f"none of its {len(ids)} agents reached the target (n < 1 mm) in its last {last} episodes",
            )
            continue
        f, a, lam, n = [], [], [], 0
        for i in succ:
            rows = good & (agent == i)
            n += int(rows.sum())
            f.append(data["force"][rows].mean(axis=0))
            a.append(data["A"][rows].mean(axis=0))
            lam.append(data["lambda"][rows].mean(axis=0))
        per_corner[c] = CornerScore(c, len(ids), succ, n, np.mean(f, axis=0), np.mean(a, axis=0), np.mean(lam, axis=0))
    ranked = [c for c in corners if per_corner[c].ranked]
    overall = None
    if ranked:
        shares = []
        for c in ranked:
            s = per_corner[c].scores
            total = s.sum()
            shares.append(s / total if total > 0 else np.zeros(M))
        overall = np.mean(shares, axis=0)
    return MuscleRanking(M, int(last), per_corner, overall, ranked, float(lambda0))


__all__ = ["CornerScore", "DEFAULT_LAST", "MuscleRanking", "rank_muscles", "read_study_tail"]
