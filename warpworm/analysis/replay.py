"""Did an agent's policy leave its corner, or did its ceilings move under its action? Replay and swap.

    warpworm replay runs/adapt --out docs/replay-adapt          # every agent that reached
    warpworm replay runs/adapt --agents 2,3 --reference first-success --last 50 --out /tmp/r

Each episode of the task is one action A held for T seconds from rest, and a muscle's tension is
A lambda pi r^2: the activation A [0-1] and the ceiling lambda [Pa] enter the physics only as
their product. For every chosen agent the replay takes its **reference** episode (by default its
last success; ``first-success`` or a 1-based episode number instead) and its **final** episodes
(the last ``--last`` ones; the policy is stochastic, so one draw does not decide), and replays
through the task's own env (the study's worm, dtype and episode duration; one world per replay,
all in one batch):

- the reference episode and every final episode as recorded: each must give back the distance the
  study recorded (the replay check);
- **ceilings alone**: the reference action at each final episode's ceilings;
- **policy alone**: each final action at the reference ceilings;
- **reference forces**: A' = min(1, A_ref lambda_ref / lambda_final) at each final episode's
  ceilings. Where no muscle needs A' > 1 (the final ceilings are nowhere below the reference's, as
  under adaptation alone with a reference before the final episodes) these are the reference
  episode's tensions exactly (to float32 rounding): the corner is then still reachable with the
  final ceilings by an action in [0, 1]^42. The report gives the most muscles any final episode
  needed clipped ("A' > 1").

Per replay kind it reports the median distance [mm] over the final episodes, the fraction within
the success radius (1 mm), and the median terminus error along the direction from the rest
terminus to the target (positive: past the target); and how much the ceilings of the muscles the
reference action drove (A_ref >= 0.5) changed by the last episode. Writes ``replay.md``,
``replay.json`` and ``replay.png`` (per agent, the median distances against the success radius).

A study with fatigue on is refused: its tension also depends on each muscle's capacity at the
episode's start, which the results do not hold. The results store A and lambda in float32, so a
float64 study's replays come back close but not bit for bit (the replay check says by how much);
an unstable recorded episode counts as given back where its replay is unstable too.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..plotting import _pyplot, save_figure
from ..study.figures import episodes_per_agent
from ..study.recorded import read_study
from ..task.reward import SUCCESS_RADIUS
from .common import add_study_arguments, agent_fields, or_nan, stamp, task_env, write_report

KINDS = ("final, as recorded", "ceilings alone", "policy alone", "reference forces")
"""The replays of every final episode, in the order of the module docstring."""
DRIVEN = 0.5
"""A muscle counts as driven by an action where its activation is at least this [-]."""


def reference_episode(success_tier: np.ndarray, reference: str) -> int | None:
    """0-based index of the agent's reference episode: its last or first success (``success_tier``
    2), or ``reference`` as a 1-based episode number; None where the agent never succeeded."""
    if reference in ("last-success", "first-success"):
        hits = np.nonzero(success_tier == 2)[0]
        if not len(hits):
            return None
        return int(hits[-1] if reference == "last-success" else hits[0])
    return int(reference) - 1


def parse_reference(text: str) -> str:
    """``--reference``: last-success, first-success or a whole episode number >= 1."""
    if text in ("last-success", "first-success"):
        return text
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be last-success, first-success or an episode number >= 1, got {text!r}"
        ) from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be an episode number >= 1, got {n}")
    return str(n)


def replay_cases(data: dict, agents: list[int], reference: str, last: int) -> tuple[list[dict], list[int]]:
    """Per chosen agent (indices into ``data["agents"]``) its reference and final episodes and the
    (activations, ceilings) rows to replay: the reference, then per final episode the four
    :data:`KINDS`. Also the agents left out because they never reached their corner."""
    cases, skipped = [], []
    for i in agents:
        episodes = int(episodes_per_agent(data)[i])
        r = reference_episode(data["success_tier"][i, :episodes], reference)
        if r is None:
            skipped.append(i)
            continue
        if not 0 <= r < episodes:
            raise ValueError(f"--reference {reference}: agent {data['agents'][i]['agent']} has episodes 1-{episodes}")
        finals = list(range(max(0, episodes - last), episodes))
        a_r, l_r = data["A"][i, r].astype(np.float64), data["lambda"][i, r].astype(np.float64)
        rows, clipped = [(a_r, l_r)], 0
        for f in finals:
            a_f, l_f = data["A"][i, f].astype(np.float64), data["lambda"][i, f].astype(np.float64)
            scaled = a_r * l_r / l_f
            clipped = max(clipped, int((scaled > 1.0).sum()))
            rows += [(a_f, l_f), (a_r, l_f), (a_f, l_r), (np.minimum(scaled, 1.0), l_f)]
        driven = a_r >= DRIVEN
        change = data["lambda"][i, finals[-1]][driven] / l_r[driven] if driven.any() else np.array([np.nan])
        cases.append(
            dict(
                **agent_fields(data["agents"][i]),
                reference_episode=r + 1,
                final_episodes=[finals[0] + 1, finals[-1] + 1],
                recorded_mm=[1e3 * float(data["distance_m"][i, e]) for e in [r, *finals]],
                muscles_clipped=clipped,
                driven=int(driven.sum()),
                driven_ceiling_change=dict(
                    median=float(np.median(change)), min=float(np.min(change)), max=float(np.max(change))
                ),
                rows=rows,
            )
        )
    return cases, skipped


def replay(cases: list[dict], config: dict, worm_toml: Path | None) -> None:
    """Run every case's rows in one batch of the task's env and summarise them into the case:
    the replay check, and per kind the median distance, the success fraction and the median
    error along rest -> target (all in mm)."""
    corners = [c["corner"] for c in cases for _ in c["rows"]]
    env = task_env(config, corners, worm_toml, device=config.get("device", "cpu"))
    env.set_state(dict(ceilings=np.array([lam for c in cases for _, lam in c["rows"]])))
    env.reset()
    _, _, _, _, info = env.step(np.array([a for c in cases for a, _ in c["rows"]]))
    record = info["final_info"]
    start = 0
    for c in cases:
        rows = slice(start, start + len(c["rows"]))
        start = rows.stop
        _summarise_case(
            c, {k: record[k][rows] for k in ("target", "terminus", "distance", "unstable")}, env.worm.rest_terminus
        )


def _summarise_case(c: dict, record: dict, rest: np.ndarray) -> None:
    """Into the case ``c``: its replays' check and per-kind summaries, from the ``record`` of its
    rows (target and terminus [m], distance [m], unstable) and the rest terminus ``rest`` [m]."""
    target, terminus = record["target"], record["terminus"]
    toward = (target - rest) / np.linalg.norm(target - rest, axis=1, keepdims=True)
    dist = 1e3 * record["distance"]
    past = 1e3 * np.einsum("ij,ij->i", terminus - target, toward)
    replayed = np.concatenate([dist[:1], dist[1 :: len(KINDS)]])  # the reference and each final as recorded
    c["replay_error_mm"] = replay_error(replayed, np.asarray(c["recorded_mm"]))
    c["reference_mm"], c["reference_past_mm"] = float(dist[0]), float(past[0])
    c["unstable_replays"] = int(record["unstable"].sum())
    c["kinds"] = {}
    for k, name in enumerate(KINDS):
        d, p = dist[1 + k :: len(KINDS)], past[1 + k :: len(KINDS)]
        with np.errstate(invalid="ignore"):  # unstable replays (NaN) count as misses
            c["kinds"][name] = dict(
                median_mm=float(np.nanmedian(d)) if np.isfinite(d).any() else None,
                success=float(np.mean(d < 1e3 * SUCCESS_RADIUS)),
                median_past_mm=float(np.nanmedian(p)) if np.isfinite(p).any() else None,
            )


def replay_error(replayed: np.ndarray, recorded: np.ndarray) -> float:
    """Largest |replayed - recorded| [same unit]; NaN (unstable) equals NaN, NaN against a number is inf."""
    both = np.isnan(replayed) & np.isnan(recorded)
    gap = np.where(both, 0.0, np.abs(replayed - recorded))
    return float(np.max(np.nan_to_num(gap, nan=np.inf)))


def _mm(v, fmt: str = ".3f") -> str:
    return "unstable" if v is None else format(v, fmt)


def _check_words(c: dict) -> str:
    """'bit for bit' where every recorded episode replays to the same float64 distance, else the gap."""
    return "bit for bit" if c["replay_error_mm"] == 0.0 else f"off by up to {1e6 * c['replay_error_mm']:.3g} nm"


def markdown(cases: list[dict], skipped: list[dict], meta: dict) -> str:
    lines = [
        f"# Replays at swapped ceilings: {meta['study']}",
        "",
        f"`{meta['command']}` ({meta['date']}; {meta['machine']}; device {meta['device']}, {meta['dtype']}). "
        f"Reference episode: {meta['reference']}; final episodes: the last {meta['last']}. "
        "Per replay kind: the median distance to the target over the final episodes [mm] (success radius 1 mm), "
        "the fraction of them within 1 mm, and in brackets the median error along the direction from the "
        "rest terminus to the target [mm] (positive: past the target). 'Replay check': the recorded episodes "
        "replayed give back the study's distances. 'A' > 1': the most muscles any final episode needed clipped "
        "for the reference forces.",
        "",
        "| agent | corner | seed | reference (past) | final episodes | replay check | "
        + " | ".join(KINDS)
        + " | A' > 1 | driven muscles' ceilings, final / reference |",
        "|---:|---:|---:|---|---|---|" + "---|" * len(KINDS) + "---:|---|",
    ]
    for c in cases:
        g = c["driven_ceiling_change"]
        kinds = " | ".join(
            f"{_mm(v['median_mm'])}, {100 * v['success']:.0f} % ({_mm(v['median_past_mm'], '+.3f')})"
            for v in c["kinds"].values()
        )
        lines.append(
            f"| {c['agent']} | {c['corner']} | {c['seed']} | {c['reference_episode']:,}: "
            f"{c['reference_mm']:.3f} ({c['reference_past_mm']:+.3f}) | "
            f"{c['final_episodes'][0]:,}-{c['final_episodes'][1]:,} | {_check_words(c)} | {kinds} | "
            f"{c['muscles_clipped']} | x{g['median']:.3f} ({g['min']:.3f}-{g['max']:.3f}) over {c['driven']} |"
        )
    if skipped:
        lines += [
            "",
            "Never reached their corner (no reference episode): "
            + ", ".join(f"agent {s['agent']} (corner {s['corner']})" for s in skipped)
            + ".",
        ]
    return "\n".join(lines) + "\n"


def figure(cases: list[dict], path: Path, title: str) -> Path:
    """``replay.png``: per agent, the reference episode's distance and each replay kind's median
    distance over the final episodes [mm], against the success radius."""
    plt = _pyplot()
    names = ("reference", *KINDS)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(cases) + 2), 4.0))
    width = 0.8 / len(names)
    x = np.arange(len(cases))
    for k, name in enumerate(names):
        values = or_nan(c["reference_mm"] if k == 0 else c["kinds"][name]["median_mm"] for c in cases)
        ax.bar(x + (k - (len(names) - 1) / 2) * width, values, width, label=name)
    ax.axhline(1e3 * SUCCESS_RADIUS, color="k", lw=0.8, ls="--", label="success radius")
    ax.set_xticks(x, [f"agent {c['agent']}\ncorner {c['corner']}" for c in cases])
    ax.set_ylabel("distance to target [mm]\n(median over the final episodes)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    return save_figure(fig, path)


HELP = "replay a study's recorded episodes with the ceilings and the actions swapped"
"""The command's line in ``warpworm --help``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``warpworm replay``'s arguments."""
    add_study_arguments(parser, "results/ and study.json", "replay.md, replay.json and replay.png")
    parser.add_argument(
        "--reference",
        type=parse_reference,
        default="last-success",
        help="last-success (default), first-success or a 1-based episode number",
    )
    parser.add_argument("--last", type=int, default=50, help="how many final episodes to replay (default 50)")
    parser.add_argument("--device", default=None, help="Warp device of the replays (default: the study's)")


def run(args: argparse.Namespace) -> int:
    """``warpworm replay``: replay the chosen agents' episodes and write the report to ``--out``."""
    data, chosen, worm_toml = read_study(
        args.study,
        args.agents,
        fatigue_refusal=(
            "cannot be replayed from its results (the tension depends on each muscle's capacity at the episode's start)"
        ),
    )
    cases, skipped = replay_cases(data, chosen, args.reference, args.last)
    if not cases:
        raise ValueError("none of the chosen agents has a reference episode (none reached its corner)")
    cfg = {**data["config"], "device": args.device or data["config"].get("device", "cpu")}
    replay(cases, cfg, worm_toml)
    from ..host import describe_host, host_words

    host = describe_host(cfg["device"])
    meta = dict(
        study=str(args.study),
        **stamp(args),
        warp=host["packages"]["warp-lang"],
        machine=host_words(host),
        device=cfg["device"],
        dtype=cfg.get("dtype", "float32"),
        reference=args.reference,
        last=args.last,
    )
    left_out = [dict(agent=int(data["agents"][i]["agent"]), corner=int(data["agents"][i]["corner"])) for i in skipped]
    for c in cases:
        c.pop("rows")
    md = markdown(cases, left_out, meta)
    write_report(
        args.out,
        {
            "replay.json": dict(
                **meta,
                kinds=list(KINDS),
                driven_threshold=DRIVEN,
                success_radius_m=SUCCESS_RADIUS,
                agents=cases,
                never_reached=left_out,
            ),
            "replay.md": md,
        },
        indent=2,
    )
    figure(
        cases,
        args.out / "replay.png",
        f"{args.study.name}: reference episode ({args.reference}) and the "
        f"last {args.last} episodes, replayed and swapped",
    )
    print(md)
    return 0
