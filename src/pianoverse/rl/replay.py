"""A preallocated numpy replay buffer that stores each observation once.

Memory: a 1M-transition buffer of 1144-d float32 observations is 1e6 x 1144 x 4 B = 4.58 GB. Storing
``next_obs`` beside ``obs`` would double that to 9.2 GB, so ``next_obs`` is implicit: transitions of one
episode sit in consecutive slots and the next observation of slot ``i`` is ``obs[i + 1]``. When an episode ends,
its final observation takes one extra slot that is never sampled as a transition (``valid`` is False there),
and the next episode starts after it. Actions (39 x 4 B), rewards and flags add ~0.16 GB per 1M.
``obs_dtype="float16"`` halves the observation memory again (2.29 GB per 1M); the 968 goal dims are 0/1 and
exact in float16, joint angles and positions keep ~3 significant digits.

The buffer can be saved and loaded whole (``state_dict``), so a resumed run samples exactly what an
uninterrupted one would.
"""

from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    """Circular buffer of (obs, action, reward, next_obs, terminated) with implicit ``next_obs``."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, obs_dtype: str = "float32") -> None:
        if capacity < 2:
            raise ValueError(f"replay capacity must be >= 2, got {capacity}")
        self.capacity, self.obs_dim, self.act_dim = capacity, obs_dim, act_dim
        self.obs = np.zeros((capacity, obs_dim), dtype=np.dtype(obs_dtype))
        self.action = np.zeros((capacity, act_dim), dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.valid = np.zeros(capacity, dtype=bool)  # slot holds a transition whose next obs is in slot + 1
        self.ptr = 0  # the slot the next transition's obs goes to
        self.in_episode = False  # obs[ptr] already holds the current observation
        self.num_added = 0
        self.used = 0  # slots [0, used) have ever been written

    def __len__(self) -> int:
        return int(self.valid.sum())

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.obs, self.action, self.reward, self.terminated, self.valid))

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        episode_end: bool,
    ) -> None:
        """Store one transition; ``episode_end`` (terminated or truncated) closes the episode."""
        i = self.ptr
        if not self.in_episode:
            self.obs[i] = obs
        self.action[i] = action
        self.reward[i] = reward
        self.terminated[i] = float(terminated)
        self.valid[i] = True
        j = (i + 1) % self.capacity
        self.obs[j] = next_obs  # overwrites the oldest slot, so it can no longer be sampled as a transition
        self.valid[j] = False
        self.num_added += 1
        self.used = max(self.used, j + 1)
        if episode_end:
            self.ptr, self.in_episode = (j + 1) % self.capacity, False
        else:
            self.ptr, self.in_episode = j, True

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """A uniform minibatch of valid transitions as float32 torch tensors."""
        valid_idx = np.flatnonzero(self.valid)
        if len(valid_idx) == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        idx = valid_idx[rng.integers(0, len(valid_idx), size=batch_size)]
        nxt = (idx + 1) % self.capacity
        return {
            "obs": torch.from_numpy(self.obs[idx].astype(np.float32, copy=False)),
            "action": torch.from_numpy(self.action[idx]),
            "reward": torch.from_numpy(self.reward[idx]),
            "next_obs": torch.from_numpy(self.obs[nxt].astype(np.float32, copy=False)),
            "terminated": torch.from_numpy(self.terminated[idx]),
        }

    def state_dict(self) -> dict[str, np.ndarray]:
        """The arrays and pointers, for ``np.savez`` in a checkpoint (only the filled part of a young buffer)."""
        n = self.used
        return {
            "obs": self.obs[:n],
            "action": self.action[:n],
            "reward": self.reward[:n],
            "terminated": self.terminated[:n],
            "valid": self.valid[:n],
            "meta": np.array(
                [self.ptr, int(self.in_episode), self.num_added, self.capacity, self.used], dtype=np.int64
            ),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        ptr, in_episode, num_added, capacity, used = (int(x) for x in state["meta"])
        if capacity != self.capacity or state["obs"].shape[1] != self.obs_dim:
            raise ValueError(
                f"checkpointed replay has capacity {capacity} x obs {state['obs'].shape[1]}, "
                f"this run has {self.capacity} x {self.obs_dim}"
            )
        n = state["obs"].shape[0]
        for name in ("obs", "action", "reward", "terminated", "valid"):
            getattr(self, name)[:n] = state[name]
            getattr(self, name)[n:] = 0
        self.ptr, self.in_episode, self.num_added, self.used = ptr, bool(in_episode), num_added, used
