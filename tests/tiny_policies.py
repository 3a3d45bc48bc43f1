"""Tiny VQBeT and SmolVLA policies that `lerobot-train` builds offline, for the policy-type table's tests.

SmolVLA's backbone is a SmolVLM whose config and processor LeRobot reads with `from_pretrained(
vlm_model_name)`; `write_tiny_smolvlm` writes both into a local folder (a 2-layer Llama text model, a
1-layer vision tower, a word-level tokenizer with SmolVLM's special tokens), so nothing comes from the
Hub and `--policy.load_vlm_weights=false` initialises the VLM at random.
"""

from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

PIXEL_FEATURES = (
    '{"observation.state": {"type": "STATE", "shape": [4]}, '
    '"observation.images.corner2": {"type": "VISUAL", "shape": [3, 64, 64]}}'
)
SMOLVLM_SPECIAL = [
    "<|im_start|>",
    "<end_of_utterance>",
    "<fake_token_around_image>",
    "<global-img>",
    "<image>",
]
WORDS = ["pick", "and", "place", "a", "puck", "to", "goal"]


def write_tiny_smolvlm(folder: Path) -> Path:
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import (
        PreTrainedTokenizerFast,
        SmolVLMConfig,
        SmolVLMImageProcessor,
        SmolVLMProcessor,
        SmolVLMVideoProcessor,
    )

    grid = [f"<row_{r}_col_{c}>" for r in range(1, 7) for c in range(1, 7)]  # SmolVLM's tile tokens
    vocab = {t: i for i, t in enumerate(["<unk>", "<pad>", *SMOLVLM_SPECIAL, *grid, *WORDS])}
    words = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    words.pre_tokenizer = pre_tokenizers.Whitespace()
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=words,
        unk_token="<unk>",
        pad_token="<pad>",
        bos_token="<|im_start|>",
        eos_token="<end_of_utterance>",
        extra_special_tokens={
            "fake_image_token": "<fake_token_around_image>",
            "image_token": "<image>",
            "end_of_utterance_token": "<end_of_utterance>",
            "global_image_token": "<global-img>",
        },
    )
    tokenizer.add_special_tokens({"additional_special_tokens": SMOLVLM_SPECIAL + grid})
    images = SmolVLMImageProcessor(
        do_resize=False,
        do_image_splitting=False,
        size={"longest_edge": 64},
        max_image_size={"longest_edge": 64},
    )
    SmolVLMProcessor(
        image_processor=images, tokenizer=tokenizer, video_processor=SmolVLMVideoProcessor(), image_seq_len=4
    ).save_pretrained(folder)
    text = {
        "model_type": "llama",
        "vocab_size": len(vocab),
        "hidden_size": 64,
        "intermediate_size": 128,
        "num_hidden_layers": 2,
        "num_attention_heads": 4,
        "num_key_value_heads": 2,
        "head_dim": 16,
        "max_position_embeddings": 256,
    }
    vision = {
        "hidden_size": 32,
        "intermediate_size": 64,
        "num_hidden_layers": 1,
        "num_attention_heads": 2,
        "image_size": 64,
        "patch_size": 16,
    }
    SmolVLMConfig(
        text_config=text, vision_config=vision, scale_factor=2, image_token_id=vocab["<image>"]
    ).save_pretrained(folder)
    return folder


def tiny_policy_flags(policy_type: str, folder: Path) -> list[str]:
    """`lerobot-train` flags for a policy of `policy_type` on the 64x64 corner2 demos, built offline."""
    local = ["--policy.push_to_hub=false", "--policy.device=cpu"]
    if policy_type == "vqbet":  # one camera and the state: Meta-World's environment_state left out
        return [
            *local,
            "--policy.type=vqbet",
            f"--policy.input_features={PIXEL_FEATURES}",
            "--policy.crop_shape=[56,56]",
            "--policy.pretrained_backbone_weights=null",
            "--policy.n_vqvae_training_steps=30",
            "--policy.vqvae_n_embed=8",
            "--policy.vqvae_embedding_dim=32",
            "--policy.vqvae_enc_hidden_dim=32",
            "--policy.gpt_n_layer=1",
            "--policy.gpt_n_head=2",
            "--policy.gpt_hidden_dim=32",
            "--policy.gpt_input_dim=32",
            "--policy.gpt_output_dim=32",
            "--steps=40",  # past the VQ-VAE phase, so the action head exists
        ]
    if policy_type == "smolvla":
        return [
            *local,
            "--policy.type=smolvla",
            f"--policy.vlm_model_name={write_tiny_smolvlm(folder / 'smolvlm')}",
            "--policy.load_vlm_weights=false",
            "--policy.resize_imgs_with_padding=[64,64]",
            "--policy.chunk_size=8",
            "--policy.n_action_steps=8",
            "--policy.num_steps=2",
            "--steps=2",
        ]
    raise ValueError(policy_type)


def keep_actions_small(checkpoint: Path) -> None:
    """Rescale the checkpoint's action unnormalisation to +-0.01 around 0: an untrained policy's
    actions are noise that leaves Meta-World's [-1, 1] action space (every branch then fails
    validity); what the test shows is the type's path through augment, not its skill."""
    (file,) = checkpoint.glob("policy_postprocessor_step_*_unnormalizer_processor.safetensors")
    stats = load_file(file)
    small = {"action.mean": 0.0, "action.std": 0.01, "action.min": -0.01, "action.max": 0.01}
    save_file({k: torch.full_like(v, small[k]) if k in small else v for k, v in stats.items()}, file)
