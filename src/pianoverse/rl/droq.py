"""DroQ (SAC with dropout + LayerNorm Q-functions) in one readable torch file, CleanRL style.

Read top to bottom: hyper-parameters, networks, the three losses, the update, the agent.
It follows kevinzakka/robopianist-rl ``sac.py`` (the code RoboPianist and RP1M trained with):

* critics: ``num_qs`` MLPs where each hidden layer is Linear -> Dropout -> LayerNorm -> activation
  (the order of robopianist-rl's ``MLP``), Xavier-uniform init, a polyak-averaged target copy;
* actor: an MLP trunk and a tanh-squashed diagonal Gaussian with log-std clamped to [-20, 2];
* the critic target uses the min over target Qs minus the entropy term ("backup entropy"), both critic and
  target run with dropout on (DroQ's training mode); the actor maximises the *mean* over Qs;
* temperature: learnable ``log alpha``, loss ``alpha * (entropy - target_entropy)``.

Every default names its source below ([RP-paper App. D Table 3], [RL-code] = kevinzakka/robopianist-rl,
[RP1M-paper App. B.2 Table 4]; docs/references.md §1.9 and §11). Two are *not* RP1M's table as printed:
``tau`` is RoboPianist's 0.005 where RP1M's table prints "EMA 0.05", and the 1-update-every-2-steps UTD is our
reading of RP1M's "update interval 2". :data:`EXPERIMENTAL` lists the options kept for experiments.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import Independent, Normal, TransformedDistribution
from torch.distributions.transforms import TanhTransform

# --- hyper-parameters ---------------------------------------------------------------------------------------

HIDDEN_DIMS = (256, 256, 256)  # [RP1M-paper Table 4 MLP [256,256,256]; RL-code sac.py hidden_dims]
LEARNING_RATE = 3e-4  # actor = critic = temperature [RP1M-paper Table 4 Adam 3e-4; RP-paper Table 3; RL-code]
BATCH_SIZE = 256  # [RP1M-paper Table 4; RP-paper Table 3]
REPLAY_SIZE = 1_000_000  # [RP1M-paper Table 4; RP-paper Table 3]
WARMUP_STEPS = 5_000  # random-action seed steps [RP-paper Table 3; RP1M Table 4]
# Target polyak rate: RoboPianist's [RP-paper Table 3; RL-code sac.py tau]. NOT RP1M's table, which prints
# "EMA 0.05" [RP1M-paper Table 4].
TAU = 0.005
CRITIC_DROPOUT = (
    0.01  # DroQ [RP1M-paper Table 4; RP-paper Table 3; RL-code run.sh --critic-dropout-rate 0.01]
)
INIT_TEMPERATURE = 1.0  # [RL-code sac.py init_temperature]; learnable [RP1M-paper Table 4]
TARGET_ENTROPY_SCALE = 0.5  # target entropy = -0.5 * |A| [RL-code sac.py]
DISCOUNT_RP1M = 0.88  # [RP1M-paper Table 4]; RoboPianist's run.sh uses 0.8, its Table 3 says 0.99
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # [RP-paper Table 3; RL-code]
# Env steps between update rounds: our reading of RP1M's "update interval 2" [RP1M-paper Table 4] as one
# gradient update every 2 env steps (UTD 0.5); RoboPianist and robopianist-rl update every step (UTD 1).
UPDATE_INTERVAL_RP1M = 2
# Options kept for experiments, off by default (not a paper setting).
EXPERIMENTAL = {
    "policy_average_rate": "evaluate and save a polyak average of the actor instead of the online actor",
}


@dataclass
class DroQConfig:
    """Every DroQ hyper-parameter. Defaults: RP1M's specialist where its Table 4 is unambiguous, each field's
    source named (docs/references.md §1.9, §11; README "DroQ specialists")."""

    hidden_dims: tuple[int, ...] = HIDDEN_DIMS
    activation: str = "gelu"  # [RP1M-paper Table 4 GeLU; RL-code default] (the RoboPianist paper says ReLU)
    num_qs: int = 2  # [RP1M-paper Table 4 "2 Qs"; RL-code num_qs]
    critic_dropout: float = CRITIC_DROPOUT
    critic_layer_norm: bool = True
    actor_lr: float = LEARNING_RATE
    critic_lr: float = LEARNING_RATE
    temp_lr: float = LEARNING_RATE
    batch_size: int = BATCH_SIZE
    replay_size: int = REPLAY_SIZE
    warmup_steps: int = WARMUP_STEPS
    tau: float = TAU  # RoboPianist's 0.005, not RP1M's printed 0.05 (see TAU)
    init_temperature: float = INIT_TEMPERATURE
    target_entropy_scale: float = TARGET_ENTROPY_SCALE
    backup_entropy: bool = True
    discount: float = DISCOUNT_RP1M  # [RP1M-paper Table 4]
    # One "update round" every `update_interval` env steps, each doing `updates_per_interval` gradient steps,
    # so the update-to-data ratio is updates_per_interval / update_interval. RP1M: 1 / 2; RoboPianist: 1 / 1.
    update_interval: int = UPDATE_INTERVAL_RP1M
    updates_per_interval: int = 1
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX
    obs_dtype: str = "float32"  # replay storage; "float16" halves memory (the 968 goal dims are 0/1 anyway)
    # Per-update polyak rate of an averaged copy of the actor that acts whenever the policy is deterministic
    # (evaluation, the saved model); exploration stays with the online actor. 0 = off: robopianist-rl evaluates
    # the online actor. Experimental (EXPERIMENTAL).
    policy_average_rate: float = 0.0

    def __post_init__(self) -> None:
        self.hidden_dims = tuple(int(h) for h in self.hidden_dims)
        if self.activation not in _ACTIVATIONS:
            raise ValueError(
                f"droq.activation must be one of {sorted(_ACTIVATIONS)}, got {self.activation!r}"
            )
        if self.update_interval < 1 or self.updates_per_interval < 0:
            raise ValueError("droq.update_interval must be >= 1 and droq.updates_per_interval >= 0")
        if self.num_qs < 1 or self.batch_size < 1:
            raise ValueError("droq.num_qs and droq.batch_size must be >= 1")
        if not 0.0 <= self.policy_average_rate <= 1.0:
            raise ValueError(f"droq.policy_average_rate must be in [0, 1], got {self.policy_average_rate}")

    @property
    def utd_ratio(self) -> float:
        return self.updates_per_interval / self.update_interval


_ACTIVATIONS = {"gelu": nn.GELU, "relu": nn.ReLU, "elu": nn.ELU, "tanh": nn.Tanh}


# --- networks -----------------------------------------------------------------------------------------------


def mlp(
    in_dim: int,
    hidden_dims: tuple[int, ...],
    out_dim: int | None,
    activation: str,
    dropout: float = 0.0,
    layer_norm: bool = False,
) -> nn.Sequential:
    """robopianist-rl's MLP: per hidden layer Linear -> Dropout -> LayerNorm -> activation; Xavier init."""
    layers: list[nn.Module] = []
    dim = in_dim
    for h in hidden_dims:
        layers.append(nn.Linear(dim, h))
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
        if layer_norm:
            layers.append(nn.LayerNorm(h))
        layers.append(_ACTIVATIONS[activation]())
        dim = h
    if out_dim is not None:
        layers.append(nn.Linear(dim, out_dim))
    for m in layers:
        if isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            nn.init.zeros_(m.bias)
    return nn.Sequential(*layers)


class Critic(nn.Module):
    """An ensemble of ``num_qs`` independent Q(s, a) MLPs; ``forward`` returns shape (num_qs, batch)."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: DroQConfig) -> None:
        super().__init__()
        self.qs = nn.ModuleList(
            mlp(
                obs_dim + act_dim,
                cfg.hidden_dims,
                1,
                cfg.activation,
                cfg.critic_dropout,
                cfg.critic_layer_norm,
            )
            for _ in range(cfg.num_qs)
        )

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, act], dim=-1)
        return torch.stack([q(x).squeeze(-1) for q in self.qs])


class Actor(nn.Module):
    """Tanh-squashed diagonal Gaussian policy with actions in [-1, 1]^act_dim."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: DroQConfig) -> None:
        super().__init__()
        self.trunk = mlp(obs_dim, cfg.hidden_dims, None, cfg.activation)
        self.mean = nn.Linear(cfg.hidden_dims[-1], act_dim)
        self.log_std = nn.Linear(cfg.hidden_dims[-1], act_dim)
        for m in (self.mean, self.log_std):
            nn.init.xavier_uniform_(m.weight)
            nn.init.zeros_(m.bias)
        self.log_std_min, self.log_std_max = cfg.log_std_min, cfg.log_std_max

    def dist(self, obs: torch.Tensor) -> TransformedDistribution:
        h = self.trunk(obs)
        log_std = self.log_std(h).clamp(self.log_std_min, self.log_std_max)
        base = Independent(Normal(self.mean(h), log_std.exp()), 1)
        # cache_size=1: log_prob of an rsample reuses the pre-tanh value (no atanh of a saturated action).
        return TransformedDistribution(base, [TanhTransform(cache_size=1)])

    def mode(self, obs: torch.Tensor) -> torch.Tensor:
        """The mean action tanh(mu), used for evaluation and by the dataset builder."""
        return torch.tanh(self.mean(self.trunk(obs)))

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action and its log-probability (summed over action dims)."""
        d = self.dist(obs)
        a = d.rsample()
        return a, d.log_prob(a)


# --- losses -------------------------------------------------------------------------------------------------


def critic_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q: torch.Tensor,
    next_log_prob: torch.Tensor,
    alpha: torch.Tensor | float,
    discount: float,
    backup_entropy: bool,
) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * (min_i Q'_i(s', a') - alpha * log pi(a'|s')).

    ``next_q`` has shape (num_qs, batch). Truncated episodes (time limit, end of a song chunk) still bootstrap,
    as in robopianist-rl, because only ``terminated`` zeroes the mask.
    """
    v = next_q.min(dim=0).values
    if backup_entropy:
        v = v - alpha * next_log_prob
    return reward + discount * (1.0 - terminated) * v


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """alpha * (entropy - target_entropy): alpha rises when the policy's entropy falls below the target."""
    entropy = -log_prob.detach().mean()
    return log_alpha.exp() * (entropy - target_entropy)


# --- agent --------------------------------------------------------------------------------------------------


class DroQ(nn.Module):
    """Actor, critic, target critic, temperature and their Adam optimisers; ``update`` does one gradient step."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: DroQConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.actor = Actor(obs_dim, act_dim, cfg)
        self.critic = Critic(obs_dim, act_dim, cfg)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        # the averaged actor (None when off); call sync_average() after changing the actor's weights by hand
        self.actor_average = (
            copy.deepcopy(self.actor).requires_grad_(False) if cfg.policy_average_rate > 0 else None
        )
        self.log_alpha = nn.Parameter(torch.tensor(math.log(cfg.init_temperature)))
        self.target_entropy = -cfg.target_entropy_scale * act_dim
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr)
        self.temp_opt = torch.optim.Adam([self.log_alpha], lr=cfg.temp_lr)
        # DroQ keeps dropout on in every critic pass of the update (online and target), like robopianist-rl.
        self.critic.train()
        self.target_critic.train()

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.exp()

    @property
    def policy_actor(self) -> Actor:
        """The actor a deterministic policy uses: the averaged copy when ``policy_average_rate`` > 0."""
        return self.actor if self.actor_average is None else self.actor_average

    def sync_average(self) -> None:
        """Restart the averaged actor from the online one (after its weights were set outside ``update``)."""
        if self.actor_average is not None:
            self.actor_average.load_state_dict(self.actor.state_dict())

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """Critic step, polyak target update, actor step, temperature step (robopianist-rl's order)."""
        obs, act, rew = batch["obs"], batch["action"], batch["reward"]
        next_obs, term = batch["next_obs"], batch["terminated"]
        alpha = self.alpha.detach()

        # Critic.
        with torch.no_grad():
            next_act, next_logp = self.actor.sample(next_obs)
            y = critic_target(
                rew,
                term,
                self.target_critic(next_obs, next_act),
                next_logp,
                alpha,
                self.cfg.discount,
                self.cfg.backup_entropy,
            )
        q = self.critic(obs, act)
        critic_loss = F.mse_loss(q, y.expand_as(q))  # mean over Qs and batch, as robopianist-rl
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        with torch.no_grad():
            for p, tp in zip(self.critic.parameters(), self.target_critic.parameters(), strict=True):
                tp.lerp_(p, self.cfg.tau)

        # Actor: maximise mean_i Q_i(s, a~pi) - alpha * log pi.
        new_act, logp = self.actor.sample(obs)
        self.critic.requires_grad_(False)  # the actor loss needs dQ/da, not critic weight gradients
        actor_q = self.critic(obs, new_act).mean(dim=0)
        self.critic.requires_grad_(True)
        actor_loss = (alpha * logp - actor_q).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        if self.actor_average is not None:
            with torch.no_grad():
                for p, ap in zip(self.actor.parameters(), self.actor_average.parameters(), strict=True):
                    ap.lerp_(p, self.cfg.policy_average_rate)

        # Temperature.
        temp_loss = temperature_loss(self.log_alpha, logp, self.target_entropy)
        self.temp_opt.zero_grad(set_to_none=True)
        temp_loss.backward()
        self.temp_opt.step()

        return {
            "critic_loss": critic_loss.item(),
            "actor_loss": actor_loss.item(),
            "temperature_loss": temp_loss.item(),
            "temperature": self.alpha.item(),
            "entropy": -logp.detach().mean().item(),
            "q": q.detach().mean().item(),
        }

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        """Actions in [-1, 1] for a (batch, obs_dim) tensor."""
        return self.policy_actor.mode(obs) if deterministic else self.actor.sample(obs)[0]

    def training_state(self) -> dict:
        """Everything an exact resume needs from the learner (weights, optimisers, temperature)."""
        average = {} if self.actor_average is None else {"actor_average": self.actor_average.state_dict()}
        return average | {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "temp_opt": self.temp_opt.state_dict(),
        }

    def load_training_state(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target_critic.load_state_dict(state["target_critic"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.temp_opt.load_state_dict(state["temp_opt"])
        if self.actor_average is not None:
            self.actor_average.load_state_dict(state["actor_average"])
