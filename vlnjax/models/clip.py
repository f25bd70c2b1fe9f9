"""A CLIP-style dual encoder of rendered views and captions (tier 3's stand-in for CLIP; DESIGN 6).

- ``ImageEncoder``: RGB-D pixels ``[..., h, w, 4]`` (RGB in [0, 1], z-depth in metres) -> ``normalize_rgbd`` ->
  the shared ``layers.ConvEncoder`` kept spatial (so "on the left" survives) -> flatten -> Dense + ReLU -> Dense
  to the joint space ``[..., D]``. With ``image_input = F > 0`` it reads instead a frozen feature vector
  ``[..., F]`` of the view (the view CNN's, ``features="cnn"``: a locked image backbone as in LiT, Zhai et al.
  2022) -> LayerNorm -> two Dense + ReLU -> Dense ``[..., D]``.
- ``TextEncoder``: tokens ``[..., L]`` (0 = padding) -> embedding + sinusoidal positions -> pre-LN transformer
  blocks with a padding mask -> masked mean -> LayerNorm -> Dense ``[..., D]``.
- ``DualEncoder``: both, L2-normalised, and a learned logit scale ``exp(log_scale)`` (CLIP: init 1/0.07, clipped
  at 100).
- ``info_nce``: the symmetric InfoNCE loss. With ``same`` (a [B, B] mask of pairs showing the same content, e.g.
  two views with equal captions' facts) every such pair is a positive with equal target weight, so duplicates in a
  batch are not pushed apart; without it the targets are the diagonal (the CLIP loss exactly).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from vlnjax.models import layers


@dataclasses.dataclass(frozen=True)
class ClipConfig:
    vocab_size: int = 64
    max_len: int = 32
    embed_dim: int = 128  # D, the joint space
    cnn_channels: Sequence[int] = (32, 64, 96)
    cnn_strides: Sequence[int] = (2, 2, 2)
    image_hidden: int = 256
    depth_scale: float = 10.0  # metres -> ~[0, 1] (sky is far = 50 m: clipped below)
    depth_clip: float = 10.0
    text_dim: int = 128
    text_layers: int = 2
    text_heads: int = 4
    init_temperature: float = 0.07
    max_logit_scale: float = 100.0
    image_input: int = 0  # 0: RGB-D pixels through the conv tower; F > 0: a frozen F-d view feature (the view CNN's)

    def __post_init__(self):
        if self.text_dim % self.text_heads:
            raise ValueError(f"ClipConfig.text_dim {self.text_dim} must be divisible by text_heads {self.text_heads}")
        if len(self.cnn_channels) != len(self.cnn_strides):
            raise ValueError("ClipConfig.cnn_channels and cnn_strides must have the same length")
        if not 0 < self.init_temperature:
            raise ValueError(f"ClipConfig.init_temperature must be > 0, got {self.init_temperature}")
        if self.image_input < 0:
            raise ValueError(f"ClipConfig.image_input must be >= 0, got {self.image_input}")
        for name in ("vocab_size", "max_len", "embed_dim", "image_hidden", "text_dim", "text_layers", "text_heads"):
            if getattr(self, name) < 1:
                raise ValueError(f"ClipConfig.{name} must be >= 1, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict, source: str = "clip config") -> "ClipConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise ValueError(f"{source}: unknown ClipConfig fields {bad}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


class ImageEncoder(nn.Module):
    cfg: ClipConfig

    @nn.compact
    def __call__(self, pixels):
        c = self.cfg
        if c.image_input:  # a frozen view feature [..., F]
            x = nn.LayerNorm(name="ln")(pixels.astype(jnp.float32))
            x = nn.relu(nn.Dense(c.image_hidden, name="fc0")(x))
            x = nn.relu(nn.Dense(c.image_hidden, name="fc")(x))
            return nn.Dense(c.embed_dim, name="proj")(x)
        lead = pixels.shape[:-3]
        p = pixels.astype(jnp.float32)
        p = jnp.concatenate([p[..., :3], jnp.minimum(p[..., 3:4], c.depth_clip)], -1)
        x = layers.normalize_rgbd(p, c.depth_scale)
        x = layers.ConvEncoder(tuple(c.cnn_channels), tuple(c.cnn_strides), c.image_hidden, spatial=True,
                               name="cnn")(x)
        x = x.reshape(lead + (-1,))
        x = nn.relu(nn.Dense(c.image_hidden, name="fc")(x))
        return nn.Dense(c.embed_dim, name="proj")(x)


class _Block(nn.Module):
    dim: int
    heads: int

    @nn.compact
    def __call__(self, x, mask):
        att_mask = mask[..., None, None, :]  # [B, 1, 1, L]: keys only (padded queries are pooled away)
        h = nn.LayerNorm(name="ln1")(x)
        x = x + nn.MultiHeadDotProductAttention(self.heads, name="attn")(h, h, mask=att_mask)
        h = nn.LayerNorm(name="ln2")(x)
        h = nn.Dense(4 * self.dim, name="fc1")(h)
        return x + nn.Dense(self.dim, name="fc2")(nn.gelu(h))


class TextEncoder(nn.Module):
    cfg: ClipConfig

    @nn.compact
    def __call__(self, tokens):
        c = self.cfg
        lead, length = tokens.shape[:-1], tokens.shape[-1]
        t = tokens.reshape(-1, length)
        mask = t != 0
        x = nn.Embed(c.vocab_size, c.text_dim, name="embed")(t)
        x = x + layers.positional_encoding(length, c.text_dim)[None]
        for i in range(c.text_layers):
            x = _Block(c.text_dim, c.text_heads, name=f"block{i}")(x, mask)
        x = layers.masked_pool(x, mask)
        x = nn.LayerNorm(name="ln")(x)
        return nn.Dense(c.embed_dim, name="proj")(x).reshape(lead + (c.embed_dim,))


def l2_normalize(x, eps: float = 1e-8):
    return x * jax.lax.rsqrt(jnp.maximum(jnp.sum(x * x, -1, keepdims=True), eps * eps))


class DualEncoder(nn.Module):
    """``__call__(pixels [B, h, w, 4], tokens [B, L])`` -> (image [B, D], text [B, D], logit scale []); the
    embeddings are unit-norm. ``encode_image`` / ``encode_text`` (methods) embed either side alone, any leading
    dims."""

    cfg: ClipConfig

    def setup(self):
        self.image = ImageEncoder(self.cfg)
        self.text = TextEncoder(self.cfg)
        self.log_scale = self.param("log_scale", nn.initializers.constant(math.log(1.0 / self.cfg.init_temperature)),
                                    ())

    def encode_image(self, pixels):
        return l2_normalize(self.image(pixels))

    def encode_text(self, tokens):
        return l2_normalize(self.text(tokens))

    def logit_scale(self):
        return jnp.minimum(jnp.exp(self.log_scale), self.cfg.max_logit_scale)

    def __call__(self, pixels, tokens):
        return self.encode_image(pixels), self.encode_text(tokens), self.logit_scale()


def info_nce(image, text, logit_scale, same=None):
    """Symmetric InfoNCE: mean of the cross-entropies image->text (rows of ``s * I T^T``) and text->image
    (columns). ``image``, ``text`` [B, D] (normalised); ``same`` optional [B, B] bool positives (the diagonal is
    always one); targets are uniform over a row's positives. Returns the scalar loss."""
    logits = logit_scale * image @ text.T
    b = logits.shape[0]
    pos = jnp.eye(b, dtype=bool) if same is None else (same | jnp.eye(b, dtype=bool))
    target = pos.astype(logits.dtype)
    i2t = -(target / target.sum(1, keepdims=True) * jax.nn.log_softmax(logits, 1)).sum(1)
    t2i = -(target / target.sum(0, keepdims=True) * jax.nn.log_softmax(logits, 0)).sum(0)
    return 0.5 * (i2t.mean() + t2i.mean())
