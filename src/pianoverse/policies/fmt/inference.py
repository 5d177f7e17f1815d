"""FMT inference path: what does not depend on flow time is computed once per control step.

Between two ODE steps only the noised action tokens and the flow-time token change. The observation tokens
and their cross-attention keys/values (every layer) are computed once per chunk; the flow-time tokens of all
the solver's times, and their keys/values, in one batched call. Each ODE step then runs the action tokens
through the decoder with ``scaled_dot_product_attention`` on plain tensors -- the same arithmetic as
``nn.TransformerDecoder`` (pre-norm, GELU, eval mode) without its per-call checks and the recomputed memory
projections. ``tests/policies/test_policy_fmt.py`` checks it against :class:`VelocityTransformer` to float tolerance.

Weights can be held in ``float32``, ``bfloat16`` (half the bytes every step streams at batch 1), ``float16``
(fbgemm's packed half-precision weights with float32 activations and accumulation, CPU only: at the few rows of
a batch-1 chunk MKL's float32 GEMM runs far below the memory bandwidth, fbgemm's packed kernel near it) or
``int8`` (dynamic per-row quantisation of the linear layers through PyTorch's fbgemm/qnnpack kernels, CPU only).
Attention itself always runs in float32, as in training ("FP32 attention", OmniPianist §FMT).

``graph="trace"`` (config ``inference_graph``) runs the whole ODE solve of a chunk as one TorchScript graph
(``torch.jit.trace`` of the solver loop, unrolled, with the weights and flow-time K/V as constants), traced once
per batch size x solver x steps: at batch 1 a small net is bound by per-op Python/dispatch overhead, not by
arithmetic, and the graph removes the Python part. ``graph="compile"`` compiles the same unrolled solve with
``torch.compile`` (inductor, with its C++ wrapper): the elementwise ops and layer norms fuse into a few kernels and no
Python runs between them. The inductor Python wrapper's per-kernel calls are as slow as the trace's ops at batch 1;
the C++ wrapper removes them. The first compile on a machine takes minutes for ``fmt-cpu-small`` at 10 steps (C++
compilation); inductor's on-disk cache (``TORCHINDUCTOR_CACHE_DIR``) makes later processes take seconds.
``benchmarks/policy.py`` measures every graph in one run.
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pianoverse.policies.common import velocity_from_sample
from pianoverse.policies.flow_solvers import integrate, solver_times

INFERENCE_DTYPES = ("float32", "bfloat16", "float16", "int8")
PACKED_DTYPES = ("float16", "int8")  # fbgemm packed weights: CPU only, eager graph only
INFERENCE_GRAPHS = ("eager", "trace", "compile")
COMPILE_OPTIONS = {"cpp_wrapper": True}  # inductor's C++ wrapper (see the module docstring)
log = logging.getLogger(__name__)


def check_graph_dtype(graph: str, dtype: str) -> None:
    """The traced and compiled graphs run float32 / bfloat16 weights; fbgemm's packed weights run eagerly only."""
    if graph != "eager" and dtype in PACKED_DTYPES:
        raise ValueError(f"fmt: inference_graph {graph!r} runs float32 / bfloat16 weights, not {dtype}")


class Linear:
    """``F.linear`` with weights held in the inference dtype; input and output stay float32."""

    def __init__(self, weight: Tensor, bias: Tensor | None, dtype: str):
        self.dtype = dtype
        w = weight.detach()
        b = None if bias is None else bias.detach().float()
        if dtype in PACKED_DTYPES and w.device.type != "cpu":
            raise ValueError(f"fmt: inference_dtype {dtype!r} runs on CPU only (fbgemm / qnnpack kernels)")
        if dtype == "int8":
            scale = w.abs().amax(dim=1).clamp_min(1e-8).float() / 127.0
            q = torch.quantize_per_channel(
                w.float(), scale, torch.zeros_like(scale, dtype=torch.long), 0, torch.qint8
            )
            self.packed = torch.ops.quantized.linear_prepack(q, b)
        elif dtype == "float16":
            self.packed = torch.ops.quantized.linear_prepack_fp16(w.float().contiguous(), b)
        else:
            self.w = w.to(torch.bfloat16 if dtype == "bfloat16" else torch.float32).contiguous()
            self.b = None if b is None else b.to(self.w.dtype)

    def __call__(self, x: Tensor) -> Tensor:
        if self.dtype == "int8":
            # reduce_range: 7-bit activations, as PyTorch's x86/fbgemm dynamic qconfig; without VNNI the int16
            # accumulation of full-range uint8 x int8 products saturates (docs/results/policy.md)
            return torch.ops.quantized.linear_dynamic(x.contiguous(), self.packed, True)
        if self.dtype == "float16":
            return torch.ops.quantized.linear_dynamic_fp16(x.contiguous(), self.packed)
        if self.dtype == "float32":
            return F.linear(x, self.w, self.b)
        return F.linear(x.to(self.w.dtype), self.w, self.b).float()

    @property
    def n_bytes(self) -> int:
        if self.dtype == "int8":
            w, b = torch.ops.quantized.linear_unpack(self.packed)
            return w.numel() + (0 if b is None else 4 * b.numel()) + 8 * w.shape[0]
        if self.dtype == "float16":
            w, b = torch.ops.quantized.linear_unpack_fp16(self.packed)
            return 2 * w.numel() + (0 if b is None else 4 * b.numel())
        return self.w.numel() * self.w.element_size() + (
            0 if self.b is None else self.b.numel() * self.b.element_size()
        )


@dataclass
class LayerNorm:
    weight: Tensor
    bias: Tensor
    eps: float

    @classmethod
    def of(cls, m: nn.LayerNorm) -> LayerNorm:
        return cls(m.weight.detach().float(), m.bias.detach().float(), m.eps)

    def __call__(self, x: Tensor) -> Tensor:
        return F.layer_norm(x, x.shape[-1:], self.weight, self.bias, self.eps)


class DecoderLayer:
    """One pre-norm ``nn.TransformerDecoderLayer`` split into the per-chunk part (memory K/V) and the per-step part."""

    def __init__(self, layer: nn.TransformerDecoderLayer, dtype: str):
        d = layer.self_attn.embed_dim
        self.n_heads = layer.self_attn.num_heads
        sa, ca = layer.self_attn, layer.multihead_attn
        self.norm1, self.norm2, self.norm3 = (
            LayerNorm.of(n) for n in (layer.norm1, layer.norm2, layer.norm3)
        )
        self.sa_qkv = Linear(sa.in_proj_weight, sa.in_proj_bias, dtype)
        self.sa_out = Linear(sa.out_proj.weight, sa.out_proj.bias, dtype)
        self.ca_q = Linear(ca.in_proj_weight[:d], ca.in_proj_bias[:d], dtype)
        self.ca_kv = Linear(ca.in_proj_weight[d:], ca.in_proj_bias[d:], dtype)
        self.ca_out = Linear(ca.out_proj.weight, ca.out_proj.bias, dtype)
        self.ff1 = Linear(layer.linear1.weight, layer.linear1.bias, dtype)
        self.ff2 = Linear(layer.linear2.weight, layer.linear2.bias, dtype)

    def memory_kv(self, memory: Tensor) -> tuple[Tensor, Tensor]:
        """(B, M, D) memory tokens -> their keys and values, each (B, heads, M, D / heads)."""
        b, m, d = memory.shape
        kv = self.ca_kv(memory).view(b, m, 2, self.n_heads, d // self.n_heads).permute(2, 0, 3, 1, 4)
        k, v = kv.unbind(0)
        return k, v

    def step(self, h: Tensor, k_mem: Tensor, v_mem: Tensor) -> Tensor:
        """Action tokens (B, H, D) through self-attention, cross-attention to the given K/V, and the MLP."""
        b, n, d = h.shape
        q, k, v = (
            self.sa_qkv(self.norm1(h))
            .view(b, n, 3, self.n_heads, d // self.n_heads)
            .permute(2, 0, 3, 1, 4)
            .unbind(0)
        )
        a = F.scaled_dot_product_attention(q, k, v)  # non-causal, no mask: as in training
        h = h + self.sa_out(a.transpose(1, 2).reshape(b, n, d))
        q = self.ca_q(self.norm2(h)).view(b, n, self.n_heads, d // self.n_heads).transpose(1, 2)
        a = F.scaled_dot_product_attention(q, k_mem, v_mem)
        h = h + self.ca_out(a.transpose(1, 2).reshape(b, n, d))
        return h + self.ff2(F.gelu(self.ff1(self.norm3(h))))

    def linears(self) -> list[Linear]:
        return [self.sa_qkv, self.sa_out, self.ca_q, self.ca_kv, self.ca_out, self.ff1, self.ff2]


class CachedVelocity:
    """The velocity net of an FMT ``VelocityTransformer`` with per-chunk caches; weights in ``dtype``.

    Build once per set of weights (:meth:`FMTPolicy.inference_net` keeps it until a parameter changes), then
    :meth:`prepare` once per control step and call :meth:`__call__` once per ODE step.
    """

    def __init__(self, net: nn.Module, dtype: str = "float32", prediction: str = "velocity"):
        """``prediction``: what ``net`` outputs, "velocity" or "sample" (the clean chunk, turned into the velocity
        here: FMTConfig.prediction)."""
        if dtype not in INFERENCE_DTYPES:
            raise ValueError(f"fmt: inference_dtype must be one of {INFERENCE_DTYPES}, got {dtype!r}")
        layer0 = net.decoder.layers[0]
        if not layer0.norm_first or layer0.activation is not F.gelu:
            raise ValueError("fmt: the cached path implements the pre-norm GELU decoder layer only")
        self.dtype = dtype
        self.prediction = prediction
        self.time_emb = net.time_emb  # float32 module, run once per chunk for all solver times
        self.step_size_emb = getattr(
            net, "step_size_emb", None
        )  # shortcut models: step-size embedding, or None
        self.action_in = Linear(net.action_in.weight, net.action_in.bias, "float32")
        self.pos_emb = net.pos_emb.detach().float()
        self.layers = [DecoderLayer(layer, dtype) for layer in net.decoder.layers]
        self.norm = LayerNorm.of(net.decoder.norm)
        self.action_out = Linear(net.action_out.weight, net.action_out.bias, "float32")
        self._kv: list[tuple[Tensor, Tensor]] = []
        self._tkv: dict[float, list[tuple[Tensor, Tensor]]] = {}
        self._time_cache: dict[tuple, dict[float, list[tuple[Tensor, Tensor]]]] = {}
        self._graphs: dict[tuple, Callable[..., Tensor]] = {}

    @torch.no_grad()
    def prepare(self, cond: Tensor, times: Sequence[float], step_size: float | None = None) -> None:
        """Cache the observation tokens' K/V of every layer (per chunk) and look up the flow-time tokens' K/V.

        ``step_size`` is the d a step-conditioned (shortcut) net is queried at for every step of this chunk
        (None = 0, the flow velocity); a net without a step input ignores it.
        """
        self._kv = [layer.memory_kv(cond.float()) for layer in self.layers]
        step = None if self.step_size_emb is None else float(step_size or 0.0)
        self._tkv = self._time_kv(tuple(float(t) for t in times), step, cond.shape[0], cond.device)

    def _time_kv(
        self, times: tuple[float, ...], step: float | None, b: int, device: torch.device
    ) -> dict[float, list]:
        """Flow-time token K/V of every layer at every solver time: they depend on the weights only, so they are
        computed once per set of weights (this object), solver schedule and step size, in one batched call."""
        key = (times, step, b, str(device))
        if key not in self._time_cache:
            t = torch.tensor(times, dtype=torch.float32, device=device)
            time_tok = self.time_emb(t)
            if step is not None:
                time_tok = time_tok + self.step_size_emb(torch.full_like(t, step))
            time_tok = time_tok[None]  # (1, N, D): the same flow time for every batch element
            per_layer = [layer.memory_kv(time_tok) for layer in self.layers]  # each (1, heads, N, d)
            self._time_cache[key] = {
                t: [
                    (k[:, :, i : i + 1].expand(b, -1, -1, -1), v[:, :, i : i + 1].expand(b, -1, -1, -1))
                    for k, v in per_layer
                ]
                for i, t in enumerate(times)
            }
        return self._time_cache[key]

    def __call__(self, x: Tensor, t: float) -> Tensor:
        """Velocity (B, H, A) of the noised chunk ``x`` at flow time ``t`` (one of the prepared times)."""
        return self._velocity(x, t, self._kv, self._tkv[float(t)])

    def _velocity(
        self, x: Tensor, t: float, kv: Sequence[tuple[Tensor, Tensor]], tkv: Sequence[tuple[Tensor, Tensor]]
    ) -> Tensor:
        h = self.action_in(x) + self.pos_emb[:, : x.shape[1]]
        for layer, (k, v), (kt, vt) in zip(self.layers, kv, tkv, strict=True):
            h = layer.step(h, torch.cat([k, kt], dim=2), torch.cat([v, vt], dim=2))
        out = self.action_out(self.norm(h))
        return velocity_from_sample(out, x, t) if self.prediction == "sample" else out

    @torch.no_grad()
    def solve(
        self,
        cond: Tensor,
        noise: Tensor,
        num_steps: int,
        solver: str = "euler",
        step_size: float | None = None,
        graph: str = "eager",
    ) -> Tensor:
        """The chunk: ``num_steps`` of ``solver`` from ``noise`` given the observation tokens ``cond``.

        ``graph="eager"`` runs :meth:`prepare` and the solver step by step in Python; ``"trace"`` and
        ``"compile"`` run the same arithmetic as one graph (same result to float tolerance;
        ``tests/policies/test_policy_fmt_inference.py``).
        """
        if graph not in INFERENCE_GRAPHS:
            raise ValueError(f"fmt: inference_graph must be one of {INFERENCE_GRAPHS}, got {graph!r}")
        times = solver_times(solver, num_steps)
        if graph == "eager":
            self.prepare(cond, times, step_size)
            return integrate(self, noise, num_steps, solver)
        kv = [t for layer in self.layers for t in layer.memory_kv(cond.float())]
        return self._graph(cond, noise, num_steps, solver, step_size, kv, graph)(noise, *kv)

    def _graph(
        self,
        cond: Tensor,
        noise: Tensor,
        num_steps: int,
        solver: str,
        step_size,
        kv: list[Tensor],
        graph: str,
    ) -> Callable[..., Tensor]:
        """The traced / compiled solver for this batch shape x solver x steps x step size (built on first use;
        a compiled one also per thread count, which inductor's CPU kernels are generated for)."""
        key = (graph, tuple(noise.shape), tuple(cond.shape), num_steps, solver, step_size, str(noise.device))
        key += (torch.get_num_threads(),) if graph == "compile" else ()
        if key not in self._graphs:
            check_graph_dtype(graph, self.dtype)
            step = None if self.step_size_emb is None else float(step_size or 0.0)
            tkv = self._time_kv(tuple(solver_times(solver, num_steps)), step, noise.shape[0], noise.device)

            def solve(x0: Tensor, *kv_flat: Tensor) -> Tensor:
                pairs = list(zip(kv_flat[::2], kv_flat[1::2], strict=True))
                return integrate(
                    lambda x, t: self._velocity(x, t, pairs, tkv[float(t)]), x0, num_steps, solver
                )

            if graph == "compile":
                log.info(
                    "fmt: compiling the %d-step %s solve (minutes the first time on a machine)",
                    num_steps,
                    solver,
                )
                start = time.perf_counter()
                built = torch.compile(solve, fullgraph=True, dynamic=False, options=COMPILE_OPTIONS)
                try:
                    built(noise, *kv)  # compiles now, not inside the first timed control step
                # a missing C++ compiler or Python headers surface here, deep in inductor
                except Exception as e:
                    first = (str(e).strip().splitlines() or [""])[0][:300]
                    raise RuntimeError(
                        "fmt: inference_graph 'compile' could not compile the ODE solve (torch inductor needs a "
                        "C++ compiler and the Python headers; scripts/setup.sh installs them, or use "
                        f"inference_graph 'trace'): {type(e).__name__}: {first}"
                    ) from e
                log.info("fmt: compiled in %.1f s", time.perf_counter() - start)
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", torch.jit.TracerWarning)
                    built = torch.jit.trace(solve, (noise, *kv), check_trace=False)
                for _ in range(2):  # the profiling executor optimises the graph over its first runs
                    built(noise, *kv)
            self._graphs[key] = built
        return self._graphs[key]

    def weight_bytes(self, per_step: bool = True) -> int:
        """Bytes of weights one ODE step reads (``per_step``) or the whole decoder holds.

        The cross-attention K/V projections run once per chunk, so they are not part of the per-step stream.
        """
        linears = [
            lin for layer in self.layers for lin in layer.linears() if not (per_step and lin is layer.ca_kv)
        ]
        return sum(lin.n_bytes for lin in linears + [self.action_in, self.action_out])
