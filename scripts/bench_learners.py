"""Benchmark the study's learners: seconds per lockstep tick spent in the PPO agents, for N agents.

    python scripts/bench_learners.py --agents 8,80 --json out/bench_learners_cpu.json       # CPU
    python scripts/bench_learners.py --agents 80 --device cuda:0 --learners sb3_loop,batched,batched_eager \
        --json out/bench_learners_gpu.json

Per tick every agent acts once on its observation and stores the transition; every ``n_steps = 2``
ticks every agent runs its PPO update (the study's agent: ``MlpPolicy``, ``n_steps=2``, SB3's
defaults otherwise: 10 epochs of one 2-sample minibatch). Two learners, the same work:

- ``sb3_loop``: SB3's own code per agent, one agent after the other in this process -- the policy
  forward of ``collect_rollouts``, ``RolloutBuffer.add``, and at a rollout's end ``predict_values``,
  ``compute_returns_and_advantage`` and ``PPO.train``. This is the compute the study's ``sb3``
  worker processes share out (without their pipes and thread hand-overs);
- ``batched``: :class:`warpworm.learners.BatchedPPO` (``act`` + ``observe``), all agents at once;
  on CUDA its update and rollout step are replayed as captured CUDA graphs (the study's default there);
- ``batched_eager``: the same on CUDA launched op by op (``cuda_graph=False``).

Observations, rewards and dones are synthetic (standard-normal observations of the study's size,
standard-normal rewards, every episode one step, as in the study); the simulation is not run.
Timed over ``--ticks`` ticks after ``--warmup`` ticks; ``--threads`` torch threads (default 1, as
the study's learners use). For the batched learner run op by op it also counts the tensor ops of two
ticks (one update), which on CUDA are what an eager tick's time goes to. ``--parts`` splits the
batched learner's tick into its parts (host wall time); ``--profile`` runs it under
``torch.profiler``: on CUDA the GPU's busy time per tick against the wall time, and the host ops
and GPU kernels that take the most. The JSON records the
platform, CPU count, torch / SB3 versions, the date and the command.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch


def study_obs_dim(device: str) -> int:
    """The study's observation size, from the bundled worm: one env on ``device`` (the learners'
    CUDA device, else the CPU), so that a GPU host needs no CPU compiler for it."""
    import warp as wp

    wp.config.quiet = True
    from warpworm.task import WormReachVectorEnv

    env = WormReachVectorEnv(1, targets=[1], device=device if device.startswith("cuda") else "cpu")
    return int(env.single_observation_space.shape[0])


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


def bench_sb3_loop(n: int, obs_dim: int, device: str, ticks: int, warmup: int) -> dict:
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import obs_as_tensor

    from warpworm.learners.batched_ppo import make_sb3_ppo
    from warpworm.study.agents import _spaces

    obs_space, act_space = _spaces(obs_dim, 42)
    models = []
    for i in range(n):
        m = make_sb3_ppo(obs_space, act_space, 101 + i, n_steps=2)
        m.policy.to(device)
        m.device = torch.device(device)
        m.rollout_buffer.device = torch.device(device)
        m.set_logger(configure(None, []))
        m._last_obs = np.zeros((1, obs_dim), np.float32)
        m._last_episode_starts = np.ones(1, bool)
        models.append(m)
    rng = np.random.default_rng(0)
    low, high = act_space.low, act_space.high

    def tick():
        new_obs = rng.standard_normal((n, 1, obs_dim)).astype(np.float32)
        rewards = rng.standard_normal((n, 1)).astype(np.float32)
        dones = np.ones(1, bool)
        for i, m in enumerate(models):
            with torch.no_grad():
                actions, values, log_probs = m.policy(obs_as_tensor(m._last_obs, m.device))
            actions = actions.cpu().numpy()
            np.clip(actions, low, high)
            m.num_timesteps += 1
            m.rollout_buffer.add(m._last_obs, actions, rewards[i], m._last_episode_starts, values, log_probs)
            m._last_obs, m._last_episode_starts = new_obs[i], dones
            if m.rollout_buffer.full:
                with torch.no_grad():
                    last = m.policy.predict_values(obs_as_tensor(new_obs[i], m.device))
                m.rollout_buffer.compute_returns_and_advantage(last_values=last, dones=dones)
                m.train()
                m.rollout_buffer.reset()

    return _time(tick, device, ticks, warmup)


def _batched_learner(n: int, obs_dim: int, device: str, cuda_graph: bool | None = None):
    """The study's ``BatchedPPO`` for ``n`` agents and one tick of it on synthetic transitions
    (``act``, then ``observe``, looked up on the learner at each call)."""
    from warpworm.learners import BatchedPPO
    from warpworm.study.agents import _spaces

    obs_space, act_space = _spaces(obs_dim, 42)
    learner = BatchedPPO(
        obs_space,
        act_space,
        [101 + i for i in range(n)],
        total_timesteps=10**9,
        device=device,
        ppo_kwargs=dict(n_steps=2),
        cuda_graph=cuda_graph,
    )
    learner.reset(np.zeros((n, obs_dim), np.float32))
    rng = np.random.default_rng(0)
    dones = np.ones(n, bool)

    def tick():
        learner.act()
        learner.observe(
            rng.standard_normal((n, obs_dim)).astype(np.float32), rng.standard_normal(n).astype(np.float32), dones
        )

    return learner, tick


def bench_batched(n: int, obs_dim: int, device: str, ticks: int, warmup: int, cuda_graph: bool | None = None) -> dict:
    learner, tick = _batched_learner(n, obs_dim, device, cuda_graph)
    out = _time(tick, device, ticks, warmup)
    if not learner.cuda_graph:  # a replayed graph dispatches no ops to count
        out.update(count_ops(tick))
    return out


def bench_batched_parts(n: int, obs_dim: int, device: str, ticks: int, warmup: int) -> dict:
    """The batched learner's tick split into its parts, as host wall time per tick [ms], each part
    inclusive of the parts it calls (``act`` holds ``noise`` and the rollout step's replay;
    ``observe`` holds, every second tick, ``train``, which holds the shuffles and the replay of the
    rollout's end: the last observations' values, GAE and the update, timed on their own too where
    they run eagerly, as on the CPU). Nothing is synchronised inside a tick,
    so a replay's time is its launch; the GPU's own time shows where the host waits for it: in
    ``act: actions to host`` (the only copy back). On CUDA with the graphs, as the study runs."""
    import warpworm.learners.batched_ppo as bp
    from warpworm.timing import timed

    learner, tick = _batched_learner(n, obs_dim, device)
    spent: defaultdict[str, float] = defaultdict(float)

    def clocked(label, fn):
        def wrapper(*args, **kwargs):
            with timed(spent, label):
                return fn(*args, **kwargs)

        return wrapper

    replay, act, to_host, shuffles = learner._replay, learner.act, torch.Tensor.cpu, bp.minibatch_permutations

    def act_timing_its_copy(*args, **kwargs):
        torch.Tensor.cpu = clocked("act: actions to host", to_host)
        try:
            return act(*args, **kwargs)
        finally:
            torch.Tensor.cpu = to_host

    learner._replay = lambda part, fn, state: clocked(f"replay: {part}", replay)(part, fn, state)
    learner.act = clocked("act", act_timing_its_copy)
    for name, label in (
        ("_noise", "act: noise"),
        ("predict_values", "observe: values of the last observations"),
        ("compute_returns_and_advantage", "observe: GAE"),
        ("train", "observe: train"),
        ("observe", "observe"),
    ):
        setattr(learner, name, clocked(label, getattr(learner, name)))
    bp.minibatch_permutations = clocked("train: shuffles", shuffles)
    try:
        for _ in range(warmup):
            tick()
        spent.clear()
        out = _time(tick, device, ticks, 0)
    finally:
        bp.minibatch_permutations = shuffles
    parts = {k: v / ticks * 1e3 for k, v in sorted(spent.items())}
    parts["outside act and observe (the synthetic data, the final sync)"] = (
        out["s_per_tick"] * 1e3 - parts["act"] - parts["observe"]
    )
    out.update(
        warmup=warmup,
        cuda_graph=learner.cuda_graph,
        eager_fallbacks=dict(learner.eager_fallbacks),
        parts_ms_per_tick=parts,
    )
    return out


def bench_batched_profile(n: int, obs_dim: int, device: str, ticks: int, warmup: int, top: int = 12) -> dict:
    """The batched learner's tick under ``torch.profiler``: on CUDA the time the GPU is busy per tick
    (the union of its kernels' and copies' intervals) against the tick's wall time, which tells the
    GPU's share from the host's; on every device the host ops with the most self time and (on CUDA)
    the kernels with the most GPU time, per tick. Profiled ticks run slower than unprofiled ones
    (the wall time here is the profiled one); ``--parts`` and the plain rows give the real times."""
    from torch.autograd import DeviceType
    from torch.profiler import ProfilerActivity, profile

    learner, tick = _batched_learner(n, obs_dim, device)
    cuda = device.startswith("cuda")
    for _ in range(warmup):  # outside the profile: the graphs are captured here
        tick()
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    with profile(activities=activities) as prof:
        wall = _time(tick, device, ticks, 0)["wall_s"]
    events = prof.events()
    on_gpu = [e for e in events if e.device_type == DeviceType.CUDA]
    busy_us, end = 0.0, -float("inf")
    for a, b in sorted((e.time_range.start, e.time_range.end) for e in on_gpu):  # the union of the intervals [us]
        busy_us += max(0.0, b - max(a, end))
        end = max(end, b)

    def per_tick(us):  # us in all -> ms per tick
        return us / ticks / 1e3

    host = sorted(
        (a for a in prof.key_averages() if a.device_type == DeviceType.CPU), key=lambda a: -a.self_cpu_time_total
    )[:top]
    kernels: defaultdict[str, list[float]] = defaultdict(lambda: [0, 0.0])
    for e in on_gpu:
        kernels[e.name][0] += 1
        kernels[e.name][1] += e.time_range.end - e.time_range.start
    out = dict(
        ticks=ticks,
        warmup=warmup,
        cuda_graph=learner.cuda_graph,
        wall_ms_per_tick_profiled=wall / ticks * 1e3,
        host_ops=[
            dict(name=a.key, calls_per_tick=a.count / ticks, self_ms_per_tick=per_tick(a.self_cpu_time_total))
            for a in host
        ],
    )
    if cuda:
        out.update(
            gpu_events_per_tick=len(on_gpu) / ticks,
            gpu_busy_ms_per_tick=per_tick(busy_us) if on_gpu else None,
            gpu_ops=[
                dict(name=k, calls_per_tick=c / ticks, ms_per_tick=per_tick(us))
                for k, (c, us) in sorted(kernels.items(), key=lambda kv: -kv[1][1])[:top]
            ],
        )
        if not on_gpu:
            out["note"] = "the profiler recorded no GPU events (is CUPTI available?)"
    return out


def count_ops(tick) -> dict:
    """The tensor ops that two ticks (one PPO update) dispatch, counted below autograd and
    ``torch.func`` (each is a kernel launch on CUDA unless it only makes a view); the same on
    every device."""
    from torch.utils._python_dispatch import TorchDispatchMode

    class _Count(TorchDispatchMode):
        views = kernels = 0

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            if func.is_view or func is torch.ops.aten._unsafe_view.default:
                _Count.views += 1
            else:
                _Count.kernels += 1
            return func(*args, **(kwargs or {}))

    with _Count():
        tick()
        tick()
    return dict(ops_per_two_ticks=_Count.views + _Count.kernels, view_ops_per_two_ticks=_Count.views)


def _time(tick, device: str, ticks: int, warmup: int) -> dict:
    for _ in range(warmup):
        tick()
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(ticks):
        tick()
    _sync(device)
    wall = time.perf_counter() - t0
    return dict(ticks=ticks, warmup=warmup, wall_s=wall, s_per_tick=wall / ticks)


LEARNERS = ("sb3_loop", "batched", "batched_eager")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agents", default="80", help="comma-separated agent counts (default 80)")
    ap.add_argument("--device", default="cpu", help="torch device of the learners: cpu or cuda:N (default cpu)")
    ap.add_argument("--ticks", type=int, default=40, help="timed ticks (default 40: 20 PPO updates)")
    ap.add_argument("--warmup", type=int, default=4, help="untimed ticks first (default 4)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as the study's learners)")
    ap.add_argument(
        "--learners",
        default="sb3_loop,batched",
        help="comma-separated: sb3_loop, batched (on CUDA its update and rollout step replayed as CUDA graphs), "
        "batched_eager (the same, launched op by op); default sb3_loop,batched",
    )
    ap.add_argument("--obs-dim", type=int, default=None, help="observation size (default: the study's worm)")
    ap.add_argument(
        "--parts",
        action="store_true",
        help="also split the batched learner's tick into its parts (host wall time per tick, ms)",
    )
    ap.add_argument(
        "--profile",
        action="store_true",
        help="also profile the batched learner's tick (torch.profiler): the GPU's busy time per tick "
        "against the wall time, and the host ops and GPU kernels that take the most",
    )
    ap.add_argument(
        "--top",
        type=int,
        default=12,
        help="with --profile: how many host ops and GPU kernels to list, most time first (default 12)",
    )
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.warmup < 0 or args.threads < 1 or args.top < 1:
        ap.error("--ticks >= 1, --warmup >= 0, --threads >= 1, --top >= 1")
    unknown = sorted(set(args.learners.split(",")) - set(LEARNERS))
    if unknown:
        ap.error(f"--learners: unknown {', '.join(unknown)} (choose from {', '.join(LEARNERS)})")
    if args.ticks % 2:
        ap.error("--ticks must be even (one PPO update every 2 ticks)")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        ap.error(f"--device {args.device}: torch sees no CUDA device")
    torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
    obs_dim = args.obs_dim or study_obs_dim(args.device)
    import stable_baselines3

    out = dict(
        date=datetime.date.today().isoformat(),
        command=" ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        platform=platform.platform(),
        machine=platform.machine(),
        processor=platform.processor(),
        cpu_count=os.cpu_count(),
        torch=torch.__version__,
        stable_baselines3=stable_baselines3.__version__,
        device=args.device,
        gpu=torch.cuda.get_device_name(args.device) if args.device.startswith("cuda") else None,
        threads=args.threads,
        obs_dim=obs_dim,
        act_dim=42,
        n_steps=2,
        rows=[],
    )
    fns = dict(
        sb3_loop=bench_sb3_loop, batched=bench_batched, batched_eager=lambda *a: bench_batched(*a, cuda_graph=False)
    )  # on CUDA: without the captured graphs
    for n in (int(x) for x in args.agents.split(",")):
        for name in args.learners.split(","):
            r = fns[name](n, obs_dim, args.device, args.ticks, args.warmup)
            row = dict(agents=n, learner=name, **r)
            out["rows"].append(row)
            ops = (
                f" ({r['ops_per_two_ticks']} tensor ops per two ticks, {r['view_ops_per_two_ticks']} of them views)"
                if "ops_per_two_ticks" in r
                else ""
            )
            print(
                f"{name:13s} {n:4d} agents on {args.device}: {r['s_per_tick'] * 1e3:8.2f} ms per tick{ops}", flush=True
            )
        if args.parts:
            r = bench_batched_parts(n, obs_dim, args.device, args.ticks, args.warmup)
            out["rows"].append(dict(agents=n, learner="batched_parts", **r))
            print(
                f"batched, {n} agents on {args.device}, its tick in parts (host wall time, inclusive; "
                f"{r['s_per_tick'] * 1e3:.2f} ms per tick in all):"
            )
            for label, ms_ in r["parts_ms_per_tick"].items():
                print(f"  {ms_:8.3f} ms  {label}")
        if args.profile:
            r = bench_batched_profile(n, obs_dim, args.device, args.ticks, args.warmup, top=args.top)
            out["rows"].append(dict(agents=n, learner="batched_profile", **r))
            busy = r.get("gpu_busy_ms_per_tick")
            print(
                f"batched, {n} agents on {args.device}, profiled: {r['wall_ms_per_tick_profiled']:.2f} ms per tick"
                + (
                    ""
                    if busy is None
                    else f", the GPU busy {busy:.2f} ms of it"
                    f" ({r['gpu_events_per_tick']:.0f} kernels and copies per tick)"
                )
                + (f"; {r['note']}" if "note" in r else "")
            )
            for kind, rows, key in (
                ("host ops (self time)", r["host_ops"], "self_ms_per_tick"),
                ("GPU kernels and copies", r.get("gpu_ops", []), "ms_per_tick"),
            ):
                if rows:
                    print(f"  {kind}, ms per tick:")
                for o in rows:
                    print(f"  {o[key]:8.3f} ms  {o['calls_per_tick']:7.1f} x  {o['name'][:90]}")
    by = {(r["agents"], r["learner"]): r["s_per_tick"] for r in out["rows"] if r["learner"] in LEARNERS}
    print(
        f"\n{out['date']}, torch {out['torch']}, SB3 {out['stable_baselines3']}, {out['platform']}, "
        f"{out['cpu_count']} CPUs, {args.threads} torch thread(s), device {args.device}"
    )
    names = args.learners.split(",")

    def ms(v):
        return "-" if v is None else f"{v * 1e3:.2f}"

    ratio = "sb3_loop" in names and "batched" in names
    print("| agents | " + " | ".join(f"{k} [ms/tick]" for k in names) + (" | sb3_loop / batched |" if ratio else " |"))
    print("|---:|" + "---:|" * (len(names) + ratio))
    for n in sorted({r["agents"] for r in out["rows"]}):
        cells = [ms(by.get((n, k))) for k in names]
        if ratio:
            cells.append(f"{by[(n, 'sb3_loop')] / by[(n, 'batched')]:.1f}x")
        print(f"| {n} | " + " | ".join(cells) + " |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
