"""A tiny random configuration of every transformers depth-estimation architecture (save_pretrained, offline).

Each keeps its architecture's flags (class tokens, register tokens, relative position bias, tiling) and
shrinks the widths and depths so a forward pass at 48x64 takes milliseconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

VIT = {"hidden_size": 32, "num_hidden_layers": 4, "num_attention_heads": 2, "intermediate_size": 64}
STAGES = {"out_indices": [1, 2, 3, 4]}
NECK = {"neck_hidden_sizes": [8, 16, 32, 32], "fusion_hidden_size": 16}


def _dinov2(t: Any, **kw: Any) -> Any:
    return t.Dinov2Config(**VIT, patch_size=14, image_size=56, reshape_hidden_states=False, **STAGES, **kw)


def tiny_configs() -> dict[str, Any]:
    """model_type -> a tiny config, for every architecture transformers 5.27 registers for depth."""
    import transformers as t

    da = {"reassemble_hidden_size": 32, "head_hidden_size": 8, **NECK}
    depth_pro_vit = {**VIT, "num_hidden_layers": 2, "patch_size": 16, "image_size": 32}
    return {
        "chmv2": t.CHMv2Config(
            backbone_config=t.DINOv3ViTConfig(
                **VIT, patch_size=16, image_size=64, return_class_token=True, **STAGES
            ),
            post_process_channels=[8, 16, 32, 32], fusion_hidden_size=16, head_hidden_size=8,
            number_output_channels=16,
        ),
        "depth_anything": t.DepthAnythingConfig(backbone_config=_dinov2(t), **da),
        "depth_pro": t.DepthProConfig(
            fusion_hidden_size=16, patch_size=32, intermediate_hook_ids=[1, 0],
            intermediate_feature_dims=[8, 8], scaled_images_feature_dims=[16, 16, 8],
            image_model_config=t.Dinov2Config(**depth_pro_vit),
            patch_model_config=t.Dinov2Config(**depth_pro_vit),
            fov_model_config=t.Dinov2Config(**depth_pro_vit),
        ),
        "dpt": t.DPTConfig(
            **VIT, image_size=64, patch_size=16, backbone_out_indices=[0, 1, 2, 3], head_in_index=-1, **NECK
        ),
        "glpn": t.GLPNConfig(
            num_encoder_blocks=4, depths=[1] * 4, sr_ratios=[8, 4, 2, 1], hidden_sizes=[8, 16, 24, 32],
            num_attention_heads=[1] * 4, decoder_hidden_size=16, mlp_ratios=[2] * 4,
        ),
        "prompt_depth_anything": t.PromptDepthAnythingConfig(backbone_config=_dinov2(t), **da),
        "tipsv2_dpt": t.Tipsv2DptConfig(
            backbone_config=t.Tipsv2VisionConfig(
                **{k: v for k, v in VIT.items() if k != "intermediate_size"}, patch_size=14, image_size=56,
                reshape_hidden_states=False, **STAGES,
            ),
            num_depth_bins=16, **NECK,
        ),
        "zoedepth": t.ZoeDepthConfig(
            backbone_config=t.BeitConfig(
                **VIT, patch_size=16, image_size=64, use_relative_position_bias=True,
                reshape_hidden_states=False, **STAGES,
            ),
            bottleneck_features=16, bin_embedding_dim=16, num_relative_features=8,
            patch_transformer_hidden_size=16, patch_transformer_intermediate_size=32,
            patch_transformer_num_attention_heads=2, **NECK,
        ),
    }  # fmt: skip


def save_tiny(folder: Path, kinds: list[str] | None = None) -> dict[str, Path]:
    """save_pretrained each architecture's tiny model (seed 0) into folder/<model_type>."""
    from transformers import AutoModelForDepthEstimation

    out = {}
    for kind, config in tiny_configs().items():
        if kinds is None or kind in kinds:
            torch.manual_seed(0)
            AutoModelForDepthEstimation.from_config(config).save_pretrained(folder / kind)
            out[kind] = folder / kind
    return out
