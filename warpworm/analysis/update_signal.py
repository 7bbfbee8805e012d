"""Do an agent's PPO updates still point at its target? Reward tiers against the value net, per rollout.

    warpworm update-signal runs/adapt --out docs/signal-adapt                # the last 500 episodes
    warpworm update-signal runs/adapt --agents 2,3 --last 1000 --out /tmp/s

The task's reward is R = -n^2 + phi(n) (n [m] the distance to the target; phi = 2 inside d = 1 mm,
0.5 from d to 2d, else 0), so between the edges of a tier the only contrast between two episodes is
the -n^2 term, 1e-10 to 1e-6. Every episode of the study ends after one action, so SB3's advantage
of an episode is exactly A = r - V(s) (GAE's gamma and lambda drop out), stored in float32, and the
update reinforces a rollout's draws in the order of their advantages (SB3's per-minibatch
normalisation keeps that order; with the study's 2-episode rollouts it makes them +-0.71 where they
differ by well over 1e-8, and 0 where they are equal). Float32 resolves rewards near 2 and 0.5 to
1.2e-7 and 3e-8, so within a tier many pairs' rewards are stored equal. Over each chosen agent's
last ``--last`` episodes (the study's very last rollout, which ends training before its update,
left out) the analysis reads, per pair of episodes within a rollout:

- whether the two lie in different reward tiers (**straddling**: the reward then ranks them by
  distance, whatever the value net says) or in one;
- the reward contrast |r1 - r2| and the value net's contrast |V(s1) - V(s2)| on the observations the
  agent acted on (rebuilt from the results: :mod:`warpworm.study.recorded`), with V from the agent's
  checkpoint that starts each block of episodes (exact for the block's first rollout; the value net
  moves with every update after it);
- whether the two float32 advantages are equal (**tied**: the pair pushes nowhere), and else
  whether the update reinforces the closer draw (its advantage is the larger): the **aligned**
  share of the untied pairs, for straddling and single-tier pairs apart; 0.5 is a coin's. Both
  use the value net saved at the block's start, so beyond its first rollout they are estimates;
  the contrasts' sizes are the robust reading.

Also the policy's exploration at those observations: the median standard deviation of its Gaussian
and the probability that a muscle's draw falls outside [0, 1] and is clipped (then a small change of
the mean moves no activation). Writes ``signal.md``, ``signal.json`` and ``signal.png``.

A study with fatigue on is refused (its observation holds each muscle's capacity, which the results
do not); so is a window that starts where the agent has no checkpoint.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..plotting import _pyplot, save_figure
from ..study.figures import episodes_per_agent
from ..study.recorded import agent_policy, checkpoints, read_study, recorded_observations
from .common import add_study_arguments, agent_fields, or_nan, stamp, task_env, write_report


def policy_readout(policy, obs: np.ndarray) -> dict:
    """The policy's value V [reward units], Gaussian standard deviation and per-muscle probability
    of a draw outside [0, 1], at each observation (float64 arrays, one row per observation)."""
    import torch

    with torch.no_grad():
        o = torch.as_tensor(obs, dtype=torch.float32, device=policy.device)
        dist = policy.get_distribution(o).distribution
        std = dist.stddev.double()
        outside = dist.cdf(torch.zeros_like(dist.mean)).double() + 1.0 - dist.cdf(torch.ones_like(dist.mean)).double()
        return dict(
            value=policy.predict_values(o).double().cpu().numpy().ravel(),
            std=std.cpu().numpy(),
            clipped=outside.cpu().numpy(),
        )


def rollout_pairs(episodes: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (j, l), j < l, of episodes (0-based, consecutive) in one rollout of ``n_steps``
    episodes: SB3 collects episodes n_steps k ... n_steps k + n_steps - 1 before each update."""
    j, l = [], []
    for start in range(int(episodes[0]) - int(episodes[0]) % n_steps, int(episodes[-1]) + 1, n_steps):
        members = [e for e in range(start, start + n_steps) if episodes[0] <= e <= episodes[-1]]
        for a in range(len(members)):
            for b in range(a + 1, len(members)):
                j.append(members[a])
                l.append(members[b])
    return np.array(j, dtype=int), np.array(l, dtype=int)


def pair_signal(
    reward: np.ndarray, value: np.ndarray, distance: np.ndarray, tier: np.ndarray, j: np.ndarray, l: np.ndarray
) -> dict:
    """Per pair of a rollout's episodes (indices ``j``, ``l`` into the window's arrays): straddling
    or single-tier, the reward and value contrasts, and how the update treats the two draws. The
    advantages are computed as SB3 stores them, in float32 (r and V rounded to float32, then
    r - V): where the two are equal the normalised advantages are both 0 and the pair pushes
    nowhere (*tied*); otherwise the pair is *aligned* where the larger advantage goes to the closer
    draw. Pairs with an unstable episode (no distance) or equal distances are left out."""
    ok = np.isfinite(distance[j]) & np.isfinite(distance[l]) & (distance[j] != distance[l])
    j, l = j[ok], l[ok]
    adv = reward.astype(np.float32) - value.astype(np.float32)
    tied = adv[j] == adv[l]
    aligned = (adv[j] > adv[l]) == (distance[j] < distance[l])
    straddle = tier[j] != tier[l]
    out = dict(pairs=int(len(j)), straddling=int(straddle.sum()))
    for name, m in (("straddling", straddle), ("single_tier", ~straddle)):
        out[f"tied_{name}"] = float(tied[m].mean()) if m.any() else None
        pushed = m & ~tied
        out[f"aligned_{name}"] = float(aligned[pushed].mean()) if pushed.any() else None
    single = ~straddle
    r32 = reward.astype(np.float32)
    out["reward_tied_single_tier"] = float(np.mean(r32[j][single] == r32[l][single])) if single.any() else None
    out["reward_contrast_single_tier"] = (
        float(np.median(np.abs(reward[j] - reward[l])[single])) if single.any() else None
    )
    out["value_contrast"] = float(np.median(np.abs(value[j] - value[l]))) if len(j) else None
    return out


def agent_signal(run_dir: Path, data: dict, i: int, last: int, start_obs: np.ndarray, dims: dict) -> dict:
    """The update signal of agent ``i`` over its last ``last`` episodes (see the module docstring)."""
    ag = data["agents"][i]
    E = int(episodes_per_agent(data)[i])
    window = np.arange(max(0, E - last), E)
    if window[0] == 0:
        raise ValueError(
            f"agent {ag['agent']}: its last {last} episodes start at the first episode, whose policy "
            "(as initialised) is not saved; choose a smaller --last"
        )
    saved = checkpoints(run_dir, int(ag["agent"]))
    if window[0] not in saved:
        raise ValueError(
            f"agent {ag['agent']}: its last {last} episodes start at episode {window[0]:,}, where it has "
            f"no checkpoint (its checkpoints: {', '.join(f'{n:,}' for n in saved) or 'none'}); "
            "choose --last so that the window starts at one"
        )
    blocks = [n for n in saved if window[0] <= n < E]  # each block read with the value net saved at its start
    layout = dims["layout"]
    obs = recorded_observations(data, i, window, start_obs, layout, dims["lambda0"])
    value = np.empty(len(window))
    std, clipped = [], []
    for start, stop in zip(blocks, [*blocks[1:], E]):
        rows = (window >= start) & (window < stop)
        read = policy_readout(agent_policy(run_dir, data, i, start, layout.size, layout.muscle_count), obs[rows])
        value[rows] = read["value"]
        std.append(read["std"])
        clipped.append(read["clipped"])
    reward, distance = data["reward"][i, window], data["distance_m"][i, window]
    tier = data["success_tier"][i, window]
    n_steps = int(data["config"]["n_steps"])
    j, l = rollout_pairs(window, n_steps)
    if E == int(data["config"]["episodes"]):  # the study's last rollout ends training before its update
        trained = j < E - (E % n_steps or n_steps)
        j, l = j[trained], l[trained]
    A = data["A"][i, window]
    return dict(
        **agent_fields(ag),
        episodes=[int(window[0]) + 1, int(window[-1]) + 1],
        checkpoints=blocks,
        success=float(np.mean(tier == 2)),
        median_value=float(np.median(value)),
        policy_std=float(np.median(np.concatenate(std))),
        clipped_draws=float(np.mean(np.concatenate(clipped))),
        activations_at_bounds=float(np.mean((A == 0.0) | (A == 1.0))),
        **pair_signal(reward, value, distance, tier, j - window[0], l - window[0]),
    )


def _share(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def _sci(v) -> str:
    return "-" if v is None else f"{v:.1e}"


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [
        f"# Update signal: {meta['study']}",
        "",
        f"`{meta['command']}` ({meta['date']}; {meta['machine']}). Per agent over its last {meta['last']} episodes, "
        "per pair of episodes within a rollout (*of N*: the pairs read; a pair whose two episodes ended at the same "
        "distance, as two draws clipped to the same action do, or with an unstable episode is left out): how many "
        "pairs straddle a reward tier; for the single-tier pairs "
        "the median reward contrast and the share whose rewards are equal in float32 (as SB3 stores them); the "
        "median value-net contrast |V(s1) - V(s2)| [reward units]; the share of pairs whose float32 advantages "
        "r - V are equal (*tied*: the update pushes neither draw), and of the others the share whose larger "
        "advantage goes to the closer draw (*aligned*; 50 % is a coin's), straddling and single-tier apart. V is "
        "the agent's value net as saved at the checkpoint(s) listed (exact for each block's first rollout, an "
        "estimate after it). 'Clipped draws': the policy's probability that a muscle's draw falls outside "
        "[0, 1]; 'at bounds': the recorded activations exactly 0 or 1.",
        "",
        "| agent | corner | seed | episodes | success | V (median) | straddling pairs | reward contrast, single tier "
        "| rewards equal in float32 | value contrast | aligned, straddling | tied, single tier "
        "| aligned, single tier | policy sd | clipped draws | at bounds |",
        "|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['agent']} | {r['corner']} | {r['seed']} | {r['episodes'][0]:,}-{r['episodes'][1]:,} "
            f"| {_share(r['success'])} | {r['median_value']:.3f} | {r['straddling']} of {r['pairs']} "
            f"| {_sci(r['reward_contrast_single_tier'])} | {_share(r['reward_tied_single_tier'])} "
            f"| {_sci(r['value_contrast'])} | {_share(r['aligned_straddling'])} "
            f"| {_share(r['tied_single_tier'])} | {_share(r['aligned_single_tier'])} | {r['policy_std']:.2f} "
            f"| {_share(r['clipped_draws'])} | {_share(r['activations_at_bounds'])} |"
        )
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path, title: str) -> Path:
    """``signal.png``: per agent, the median reward and value contrasts [reward units] (left) and the
    shares of straddling and aligned pairs with the success over the window (right)."""
    plt = _pyplot()
    x = np.arange(len(rows))
    labels = [f"agent {r['agent']}\ncorner {r['corner']}" for r in rows]
    fig, (left, right) = plt.subplots(1, 2, figsize=(max(8.0, 0.9 * len(rows) + 4), 3.8))
    left.semilogy(x, or_nan(r["reward_contrast_single_tier"] for r in rows), "o", label="reward, single-tier pairs")
    left.semilogy(x, or_nan(r["value_contrast"] for r in rows), "s", label="value net")
    left.set_xticks(x, labels, fontsize=7)
    left.set_ylabel("median contrast within a rollout\n[reward units]")
    left.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    right.bar(x - 0.2, [r["straddling"] / max(r["pairs"], 1) for r in rows], 0.4, label="pairs straddling a tier")
    right.bar(
        x + 0.2, or_nan(r["aligned_single_tier"] for r in rows), 0.4, label="single-tier pairs: closer draw reinforced"
    )
    right.plot(x, [r["success"] for r in rows], "kD", ms=5, label="success over the window")
    right.axhline(0.5, color="grey", lw=0.8, ls=":")
    right.set_ylim(0, 1.05)
    right.set_ylabel("share")
    right.set_xticks(x, labels, fontsize=7)
    right.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)


HELP = "what ordered each PPO update of a study's agents: reward tiers against the value net"
"""The command's line in ``warpworm --help``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``warpworm update-signal``'s arguments."""
    add_study_arguments(parser, "results/, agents/ and study.json", "signal.md, signal.json and signal.png")
    parser.add_argument(
        "--last",
        type=int,
        default=500,
        help="episodes at the end of each agent's run to read (default 500); the window must start at a checkpoint",
    )


def run(args: argparse.Namespace) -> int:
    """``warpworm update-signal``: read the chosen agents' update signal and write the report to ``--out``."""
    data, chosen, toml = read_study(
        args.study,
        args.agents,
        fatigue_refusal=(
            "cannot be read: its observation holds each muscle's capacity at the episode's start, which the results "
            "do not"
        ),
    )
    env = task_env(data["config"], [int(data["agents"][i]["corner"]) for i in chosen], toml)
    start_obs, _ = env.reset(seed=0)
    dims = dict(layout=env.observation_layout, lambda0=env.lambda0)
    rows = [agent_signal(args.study, data, i, args.last, start_obs[k], dims) for k, i in enumerate(chosen)]
    from ..host import describe_host, host_words

    meta = dict(study=str(args.study), **stamp(args), machine=host_words(describe_host("cpu")), last=args.last)
    md = markdown(rows, meta)
    write_report(args.out, {"signal.json": dict(**meta, agents=rows), "signal.md": md}, indent=2)
    figure(rows, args.out / "signal.png", f"{args.study.name}: the last {args.last} episodes' update signal")
    print(md)
    return 0
