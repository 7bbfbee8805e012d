"""Compare studies that differ in their muscle options (adaptation, atrophy, fatigue), corner by corner.

    python scripts/compare_studies.py runs/adapt runs/atrophy runs/fatigue --out docs/muscle-options --figure

A run may also be the ``comparison.json`` of an earlier comparison: its rows are taken as they are
(a study summarised where its per-episode results are, compared where the others are).

For each study and corner (adaptive agents): the best rolling mean reward (100 episodes) and the
agents that reached the target (an episode within d = 1 mm) with their mean first-success episode;
at each agent's last episode the ceilings (mean lambda / lambda_0, the muscles below lambda_0 and at
the cap) and, where the study ran with fatigue, the mean capacity f; and the mean activation of the
muscles over the last 500 episodes (the muscles kept in use: mean A >= 0.1). Writes
``comparison.md`` and ``comparison.json`` to ``--out`` and, with ``--figure``, ``comparison.png``:
per study, each muscle's final ceiling against its mean activation over the last 500 episodes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from warpworm.study.figures import load, rolling_mean
from warpworm.worm import LatticeWormConfig

USED = 0.1  # mean activation from which a muscle counts as kept in use


def condition(config: dict) -> str:
    parts = ["adaptation"]
    parts += ["atrophy"] * bool(config.get("atrophy")) + ["fatigue"] * bool(config.get("fatigue"))
    return " + ".join(parts)


def summarise(run: Path, last: int = 500) -> dict:
    data = load(run)
    lam0 = LatticeWormConfig.from_toml().force_ceiling
    cap = LatticeWormConfig.from_toml().force_ceiling_cap
    roll = rolling_mean(data["reward"], data["unstable"])
    out = dict(run=str(run), condition=condition(data["config"]), episodes=int(data["reward"].shape[1]), corners={})
    for c in sorted({a["corner"] for a in data["agents"] if a["adaptive"]}):
        ids = [a["agent"] for a in data["agents"] if a["corner"] == c and a["adaptive"]]
        firsts, lam_end, used, cap_end = [], [], [], []
        for i in ids:
            n = int(np.isfinite(data["reward"][i]).sum())
            hit = np.nonzero(data["success_tier"][i, :n] == 2)[0]
            firsts.append(hit[0] + 1 if len(hit) else np.nan)
            lam_end.append(data["lambda"][i, n - 1] / lam0)
            used.append(np.nanmean(data["A"][i, max(0, n - last): n], axis=0))
            if "capacity" in data:
                cap_end.append(data["capacity"][i, n - 1])
        lam_end, used = np.array(lam_end), np.array(used)
        f = np.array(firsts, float)
        out["corners"][c] = dict(
            agents=len(ids), best_reward=float(np.mean([np.nanmax(roll[i]) for i in ids])),
            reached=int(np.isfinite(f).sum()), first_success=float(np.nanmean(f)) if np.isfinite(f).any() else None,
            lambda_mean=float(lam_end.mean()), below_lambda0=float(np.mean(np.sum(lam_end < 1.0 - 1e-9, axis=1))),
            at_cap=float(np.mean(np.sum(lam_end >= cap - 1e-6, axis=1))),
            kept_in_use=float(np.mean(np.sum(used >= USED, axis=1))),
            capacity_mean=float(np.mean(cap_end)) if cap_end else None,
            final_lambda=lam_end.tolist(), mean_activation=used.tolist())
    return out


def table(rows: list[dict]) -> str:
    lines = ["| condition | corner | best rolling reward | reached (first success, episode) | lambda / lambda_0 "
             "at the end (mean) | muscles below lambda_0 | at the cap | kept in use (mean A >= 0.1) | capacity f |",
             "|---|---:|---:|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        for c, s in r["corners"].items():
            first = f"{s['reached']} of {s['agents']}" + (f" ({s['first_success']:.0f})" if s["first_success"] else "")
            capf = "-" if s["capacity_mean"] is None else f"{s['capacity_mean']:.3f}"
            lines.append(f"| {r['condition']} | {c} | {s['best_reward']:.3f} | {first} | {s['lambda_mean']:.2f} | "
                         f"{s['below_lambda0']:.1f} | {s['at_cap']:.1f} | {s['kept_in_use']:.1f} | {capf} |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.6), sharey=True, squeeze=False)
    for ax, r in zip(axes[0], rows):
        for c, s in r["corners"].items():
            ax.scatter(np.ravel(s["mean_activation"]), np.ravel(s["final_lambda"]), s=8, label=f"corner {c}")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_title(r["condition"], fontsize=9)
        ax.set_xlabel("mean activation, last 500 episodes")
    axes[0, 0].set_ylabel("lambda / lambda_0 at the end")
    axes[0, -1].legend(fontsize=7)
    fig.suptitle("each muscle of each adaptive agent: final ceiling against use")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path,
                   help="study directories, or the comparison.json of an earlier comparison (its rows as they are)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--figure", action="store_true", help="also draw comparison.png")
    args = p.parse_args()
    missing = [str(r) for r in args.runs if not (r.suffix == ".json" and r.is_file()) and not (r / "study.json").exists()]
    if missing:
        raise SystemExit(f"compare_studies.py: error: neither a study directory (study.json missing) nor a "
                         f"comparison.json: {', '.join(missing)}")
    rows = [row for r in args.runs for row in (json.loads(r.read_text()) if r.suffix == ".json" else [summarise(r)])]
    args.out.mkdir(parents=True, exist_ok=True)
    md = table(rows)
    (args.out / "comparison.md").write_text(md)
    (args.out / "comparison.json").write_text(json.dumps(rows, indent=1))
    print(md)
    if args.figure:
        print(f"wrote {figure(rows, args.out / 'comparison.png')}")


if __name__ == "__main__":
    main()
