"""Agent worker processes of a study: genuine SB3 PPO agents, each learning through ``model.learn``
on a one-worm lockstep view of the shared batched simulation.

A worker owns a few agents and runs each agent's ``learn`` in its own thread. An agent's env,
:class:`LockstepView`, is an SB3 ``VecEnv`` with one env: ``step_async`` hands the action to the
worker's router, ``step_wait`` waits for that agent's result of the tick. The router wakes its
agents one at a time (a baton: an agent computes from the moment its result arrives until it
hands in its next action, PPO update included) and sends the actions of all its agents to the
simulation process in one message per tick. Each agent keeps its own random-number state
(torch, NumPy, ``random``), swapped in while it holds the baton, so an agent's trajectory does
not depend on which agents share its worker -- the same agent alone gives the same transitions.
No PPO is re-implemented: rollouts, advantages and updates are SB3's own.

Messages (pickled over a ``multiprocessing`` pipe):

- worker -> hub: ``("actions", {agent: action}, {agent: saved_episode})`` once per tick, then
  ``("done", None, {...})`` when every agent of the worker has finished;
- hub -> worker: ``("results", {agent: (obs, reward, done, info)})``.
"""

from __future__ import annotations

import queue
import random
import threading
from pathlib import Path
from typing import Any

import numpy as np


def _spaces(obs_dim: int, act_dim: int):
    import gymnasium as gym

    return (gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32), gym.spaces.Box(0.0, 1.0, (act_dim,), np.float32))


def make_view_class():
    """The :class:`LockstepView` class (built lazily so the hub process need not import SB3 early)."""
    from stable_baselines3.common.vec_env import VecEnv

    from ..task.sb3 import OneEnvMethods

    class LockstepView(OneEnvMethods, VecEnv):
        """One agent's window on the batched simulation (an SB3 ``VecEnv`` with one env)."""

        render_mode = None

        def __init__(self, agent: int, obs_dim: int, act_dim: int, first_obs: np.ndarray, outbox: queue.Queue):
            obs_space, act_space = _spaces(obs_dim, act_dim)
            super().__init__(1, obs_space, act_space)
            self.agent, self._obs, self._outbox = agent, first_obs[None].astype(np.float32), outbox
            self.inbox: queue.Queue = queue.Queue()
            self.rng_state = None

        def save_rng(self):
            import torch

            self.rng_state = (torch.get_rng_state(), np.random.get_state(), random.getstate())

        def restore_rng(self):
            import torch

            if self.rng_state is not None:
                torch.set_rng_state(self.rng_state[0])
                np.random.set_state(self.rng_state[1])
                random.setstate(self.rng_state[2])

        def reset(self):
            return self._obs.copy()  # episodes restart in the hub (SAME_STEP); this is the current observation

        def step_async(self, actions):
            self.save_rng()  # the baton goes back to the router
            self._outbox.put((self.agent, np.asarray(actions, dtype=np.float64).reshape(-1)))

        def step_wait(self):
            obs, reward, done, info = self.inbox.get()
            if obs is None:
                raise EOFError("the study's simulation process went away")
            self.restore_rng()
            self._obs = obs[None].astype(np.float32)
            return self._obs.copy(), np.array([reward], np.float32), np.array([done]), [info]

    return LockstepView


def worker_main(
    conn,
    agents: list[dict],
    obs_dim: int,
    act_dim: int,
    first_obs: dict,
    run_dir: str,
    episodes: int,
    start_episode: int,
    checkpoint_every: int,
    n_steps: int,
    policy_device: str,
) -> None:
    """Entry point of one worker process (see the module docstring)."""
    import warnings

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed

    from ..rundir.files import save_sb3_atomic

    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
    LockstepView = make_view_class()
    outbox: queue.Queue = queue.Queue()
    saved: dict[int, int] = {}
    errors: list = []
    views, models = {}, {}
    ckpt_dir = Path(run_dir) / "agents"
    for spec in agents:
        aid = spec["agent"]
        view = LockstepView(aid, obs_dim, act_dim, first_obs[aid], outbox)
        views[aid] = view
        path = ckpt_dir / f"agent{aid:03d}_ep{start_episode:07d}.zip"
        if start_episode > 0:
            models[aid] = PPO.load(str(path), env=view, device=policy_device)
            set_random_seed(spec["seed"] + start_episode)
        else:
            models[aid] = PPO("MlpPolicy", view, n_steps=n_steps, seed=spec["seed"], device=policy_device, verbose=0)
        view.save_rng()  # this agent's stream starts here, whatever the other agents do

    class _Stop(BaseCallback):
        def __init__(self, aid: int):
            super().__init__()
            self.aid, self.done_episodes = aid, start_episode

        def _on_rollout_start(self) -> None:
            n = self.done_episodes
            if n > start_episode and n % checkpoint_every == 0:
                save_sb3_atomic(self.model, ckpt_dir / f"agent{self.aid:03d}_ep{n:07d}.zip")
                saved[self.aid] = n

        def _on_step(self) -> bool:
            self.done_episodes += int(np.sum(self.locals["dones"]))
            return self.done_episodes < episodes

    def run(aid: int) -> None:
        try:
            views[aid].restore_rng()
            model = models[aid]
            remaining = episodes - start_episode
            model.learn(
                total_timesteps=model.num_timesteps + remaining + n_steps,
                callback=_Stop(aid),
                reset_num_timesteps=start_episode == 0,
            )
            save_sb3_atomic(model, ckpt_dir / f"agent{aid:03d}_final.zip")
        except EOFError:
            pass
        except OSError as exc:  # a write that failed: the hub reports it as such
            errors.append(("OSError", exc.errno, exc.strerror or str(exc)))
        except Exception as exc:  # reported to the hub
            errors.append(repr(exc))
        finally:
            outbox.put((aid, None))

    threads = {aid: threading.Thread(target=run, args=(aid,), daemon=True) for aid in models}
    live = list(models)
    results: dict = {}
    first = True
    try:
        while live:
            actions: dict[int, Any] = {}
            for aid in list(live):  # one agent at a time: it runs until it hands in its next action
                if first:
                    threads[aid].start()
                else:
                    views[aid].inbox.put(results[aid])
                got, action = outbox.get()
                if action is None:
                    live.remove(got)
                else:
                    actions[got] = action
            first = False
            if errors:
                conn.send(("error", errors, dict(saved)))
                return
            if not actions:
                break
            conn.send(("actions", actions, dict(saved)))
            kind, results = conn.recv()
        conn.send(("done", None, dict(saved)))
    except (EOFError, BrokenPipeError, ConnectionResetError):
        for v in views.values():
            v.inbox.put((None, None, None, None))
