"""Piano-playing policies as LeRobot policy types: ``fmt`` (Flow Matching Transformer), ``fm_unet``, ``ddim_unet``.

Each type follows LeRobot's three-file layout (``configuration_*``, ``modeling_*``, ``processor_*``) so that
``lerobot-train --policy.type=<type>`` finds it once the plugin dists under ``policies/`` are installed.
Shared pieces live in :mod:`pianoverse.policies.common` (observation tokens, flow/DDIM maths, action queues),
:mod:`pianoverse.policies.unet1d` (the Chi et al. temporal U-Net) and :mod:`pianoverse.policies.checkpoint`
(safetensors-only, strict loading). Hub push/download is :mod:`pianoverse.policies.hub`.
"""

POLICY_TYPES = ("fmt", "fm_unet", "ddim_unet")


def register_all() -> None:
    """Import every policy package so its config is registered with LeRobot (library use, no plugin scan)."""
    import pianoverse.policies.ddim_unet  # noqa: F401
    import pianoverse.policies.fm_unet  # noqa: F401
    import pianoverse.policies.fmt  # noqa: F401
