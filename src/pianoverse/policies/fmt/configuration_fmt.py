"""``FMTConfig``: every hyper-parameter of the Flow Matching Transformer (LeRobot policy type ``fmt``).

Defaults are the OmniPianist paper's FMT settings [OmniPianist, arXiv 2511.02504, docs/references.md §3]:
12 layers, 12 heads, 768 wide, attention dropout 0.1, horizons prediction 4 / action 1 / observation 2,
AdamW lr 1e-4, weight decay 1e-3, BF16 with FP32 attention, 10 Euler steps at inference.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import CosineDecayWithWarmupSchedulerConfig

from pianoverse.policies.common import check_layout_features
from pianoverse.policies.config_common import ChunkPolicyConfigMixin, default_normalization
from pianoverse.policies.flow_solvers import check_solver
from pianoverse.policies.fmt.inference import INFERENCE_DTYPES, INFERENCE_GRAPHS, check_graph_dtype
from pianoverse.policies.shortcut import check_max_steps

# [OmniPianist §FMT] — docs/references.md §3
PAPER_N_LAYERS = 12
PAPER_N_HEADS = 12
PAPER_DIM = 768
PAPER_ATTN_DROPOUT = 0.1
PAPER_HORIZON, PAPER_N_ACTION_STEPS, PAPER_N_OBS_STEPS = 4, 1, 2
PAPER_LR, PAPER_WEIGHT_DECAY = 1e-4, 1e-3
PAPER_EULER_STEPS = 10
DTYPES = ("float32", "bfloat16")
FEW_STEP = ("none", "shortcut")
PREDICTIONS = ("velocity", "sample")
# [Frans et al. 2024, One Step Diffusion via Shortcut Models] — docs/references.md §10
SHORTCUT_FRACTION = (
    0.25  # share of each batch that trains the self-consistency target (the rest: flow, d = 0)
)
SHORTCUT_MAX_STEPS = 128  # M: step sizes 1, 1/2, ..., 1/M; the finest is the flow itself


@PreTrainedConfig.register_subclass("fmt")
@dataclass
class FMTConfig(ChunkPolicyConfigMixin, PreTrainedConfig):
    """Flow Matching Transformer. Time runs t=0 (noise) -> t=1 (actions); ``a_t = (1 - t) a0 + t a1``.

    Alignment: the observation window is frames [t - n_obs_steps + 1, ..., t] and the predicted chunk is the
    actions at frames [t, ..., t + horizon - 1] (the chunk starts at the current frame, unlike Diffusion
    Policy's chunk that starts at the oldest observed frame). ``select_action`` runs the first
    ``n_action_steps`` of each chunk. Chunk steps past the episode end are padded and masked out of the loss.
    """

    # Horizons
    n_obs_steps: int = PAPER_N_OBS_STEPS
    horizon: int = PAPER_HORIZON  # prediction horizon (chunk length)
    n_action_steps: int = PAPER_N_ACTION_STEPS
    # None -> n_action_steps - 1: every sampled start frame has all its executed actions inside the episode
    drop_n_last_frames: int | None = None

    # Architecture
    dim: int = PAPER_DIM
    n_layers: int = PAPER_N_LAYERS
    n_heads: int = PAPER_N_HEADS
    ff_mult: int = 4
    dropout: float = PAPER_ATTN_DROPOUT  # attention and feed-forward dropout in the decoder
    time_scale: float = 1000.0  # flow time t in [0, 1] is scaled by this before the sinusoidal embedding

    # Flow matching inference
    num_inference_steps: int = PAPER_EULER_STEPS  # ODE solver steps (a 2nd-order step costs 2 velocity calls)
    ode_solver: str = "euler"  # euler (the paper's) | midpoint | heun: pianoverse.policies.flow_solvers
    clip_sample: bool = True  # clamp sampled actions to [-1, 1] (the MIN_MAX-normalised action bounds)
    # Weights of the velocity net at inference (eval mode): float32 | bfloat16 | float16 (CPU, fbgemm packed
    # half weights, float32 arithmetic) | int8 (CPU, dynamic per-row quantisation); attention runs in float32.
    # Training is unaffected. pianoverse.policies.fmt.inference
    inference_dtype: str = "float32"
    # eager | trace: the ODE solve of a chunk as one TorchScript graph (no per-op Python overhead) | compile: the
    # same solve compiled by torch.compile (inductor, C++ wrapper; minutes the first time on a machine, then
    # cached). trace and compile run float32 / bfloat16 weights. pianoverse.policies.fmt.inference
    inference_graph: str = "eager"

    # What the net outputs: "velocity" (u = a1 - a0, the paper's) | "sample" (the clean chunk a1 itself, trained
    # with the MSE to a1; the sampler turns it into the velocity (a1_hat - a_t) / (1 - t)). A deterministic
    # expert's chunk is one point per observation: regressing it directly is what the net has to learn at every
    # t, where the velocity target also carries the noise a0. pianoverse.policies.common.velocity_from_sample
    prediction: str = "velocity"

    # Few-step training option: "none" (plain flow matching, the paper's) | "shortcut" (the velocity net is
    # also conditioned on the step size d, and a share of each batch trains one step of 2d to match two of d;
    # N-step sampling then queries d = 1 / N). pianoverse.policies.shortcut
    few_step: str = "none"
    shortcut_fraction: float = SHORTCUT_FRACTION
    shortcut_max_steps: int = SHORTCUT_MAX_STEPS

    # Precision: "bfloat16" = bf16 autocast with FP32 attention, on CUDA only (lerobot-train reads `dtype`)
    dtype: str = "float32"

    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=default_normalization)

    # Optimiser preset (used by lerobot-train unless --use_policy_training_preset=false)
    optimizer_lr: float = PAPER_LR
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = PAPER_WEIGHT_DECAY
    optimizer_grad_clip_norm: float = 10.0
    # 0 = constant lr (the paper states no schedule); > 0 = linear warm-up, then constant
    scheduler_warmup_steps: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.drop_n_last_frames is None:
            self.drop_n_last_frames = self.n_action_steps - 1
        if self.dtype not in DTYPES:
            raise ValueError(f"fmt: dtype must be one of {DTYPES}, got {self.dtype!r}")
        if self.dtype == "bfloat16" and not str(self.device).startswith("cuda"):
            logging.warning(
                "fmt: bfloat16 autocast is used on CUDA only; device %s runs float32", self.device
            )
            self.dtype = "float32"
        if self.inference_dtype not in INFERENCE_DTYPES:
            raise ValueError(
                f"fmt: inference_dtype must be one of {INFERENCE_DTYPES}, got {self.inference_dtype!r}"
            )
        if self.inference_graph not in INFERENCE_GRAPHS:
            raise ValueError(
                f"fmt: inference_graph must be one of {INFERENCE_GRAPHS}, got {self.inference_graph!r}"
            )
        check_graph_dtype(self.inference_graph, self.inference_dtype)
        check_solver(self.ode_solver, self.num_inference_steps)
        if self.few_step not in FEW_STEP:
            raise ValueError(f"fmt: few_step must be one of {FEW_STEP}, got {self.few_step!r}")
        if not 0.0 < self.shortcut_fraction < 1.0:
            raise ValueError(f"fmt: shortcut_fraction must be in (0, 1), got {self.shortcut_fraction}")
        check_max_steps(self.shortcut_max_steps)
        if self.prediction not in PREDICTIONS:
            raise ValueError(f"fmt: prediction must be one of {PREDICTIONS}, got {self.prediction!r}")
        if self.prediction == "sample" and self.few_step == "shortcut":
            raise ValueError(
                "fmt: few_step 'shortcut' trains step velocities; it needs prediction 'velocity'"
            )
        if self.dim % self.n_heads:
            raise ValueError(f"fmt: dim ({self.dim}) must be divisible by n_heads ({self.n_heads})")
        if not 1 <= self.n_action_steps <= self.horizon:
            raise ValueError(
                f"fmt: need 1 <= n_action_steps ({self.n_action_steps}) <= horizon ({self.horizon})"
            )
        if self.n_obs_steps < 1 or self.num_inference_steps < 1:
            raise ValueError("fmt: n_obs_steps and num_inference_steps must be >= 1")

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig | None:
        if self.scheduler_warmup_steps <= 0:
            return None
        # decay_lr == peak_lr turns the cosine schedule into warm-up + constant
        return CosineDecayWithWarmupSchedulerConfig(
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=max(self.scheduler_warmup_steps + 1, 10 * self.scheduler_warmup_steps),
            peak_lr=self.optimizer_lr,
            decay_lr=self.optimizer_lr,
        )

    def validate_features(self) -> None:
        check_layout_features(self, "fmt")
