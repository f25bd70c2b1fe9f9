"""The view CNN behind ``features="cnn"``: a small ResNet (He et al. 2016) over rendered RGB-D views, pretrained
only on object recognition (``vlnjax.train.pretrain_cnn``), whose pooled penultimate layer is the VLN view feature
(the analog of R2R's ImageNet ResNet-152 features).

Architecture (``ViewCNNConfig`` defaults, 64 x 64 x 4 input):

    normalize_rgbd (RGB -> [-1, 1], depth clipped at 10 m / 10)
    stem    3x3 conv, 24, stride 2 + ReLU            -> 32 x 32 x 24
            2x2 average pool, stride 2               -> 16 x 16 x 24
    stage1  basic block 24                           -> 16 x 16 x 24
    stage2  basic block 48, stride 2                 ->  8 x  8 x 48
    stage3  basic block 96, stride 2                 ->  4 x  4 x 96
    stage4  basic block 192, stride 2                ->  2 x  2 x 192
    expand  1x1 conv, 512 + ReLU (ResNet-50's 4x expansion of the last stage) -> global mean pool -> 512-d feature
    head    Dense 21: logits of "object class c is visible" (multi-label)

A basic block is two 3x3 convolutions with a ReLU between, added to the input (a 1x1 strided projection when the
shape changes), then a ReLU. No normalisation layers: the function is the same in training and use (no batch
statistics), and the second convolution of each block starts at zero so every block starts as its shortcut.
About 20 MFLOP per 64 x 64 view (``flops``: 2 x the convolutions' multiply-adds); 0.80 M parameters. Sized for
the 2-core CPU the quickstart runs on: render + CNN of one view cost about as much as each other there.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import flax.linen as nn
import jax.numpy as jnp

from vlnjax.env import constants as C


def normalize_rgbd(pixels, depth_scale: float):
    """RGB-D [..., 4] (RGB in [0, 1], depth in metres) -> zero-centred RGB and depth / depth_scale."""
    if pixels.shape[-1] != 4:
        raise ValueError(f"pixels must be RGB-D [..., h, w, 4], got shape {pixels.shape}")
    if not jnp.issubdtype(pixels.dtype, jnp.floating):
        raise ValueError(f"pixels must be float (RGB in [0, 1], depth in metres), got dtype {pixels.dtype}")
    p = pixels.astype(jnp.float32)
    return jnp.concatenate([p[..., :3] * 2.0 - 1.0, p[..., 3:4] / depth_scale], -1)


@dataclasses.dataclass(frozen=True)
class ViewCNNConfig:
    channels: Sequence[int] = (24, 48, 96, 192)
    feature_dim: int = 512
    num_classes: int = C.NUM_OBJECT_CLASSES
    depth_clip: float = 10.0  # metres (sky is far = 50 m)
    depth_scale: float = 10.0

    def __post_init__(self):
        if not self.channels or min(self.channels) < 1 or self.feature_dim < 1 or self.num_classes < 1:
            raise ValueError(f"ViewCNNConfig: channels, feature_dim and num_classes must be positive, got {self}")

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "ViewCNNConfig":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


class BasicBlock(nn.Module):
    channels: int
    stride: int = 1

    @nn.compact
    def __call__(self, x):
        s = (self.stride, self.stride)
        y = nn.relu(nn.Conv(self.channels, (3, 3), s, padding=1, name="conv1")(x))
        y = nn.Conv(self.channels, (3, 3), padding=1, kernel_init=nn.initializers.zeros, name="conv2")(y)
        if self.stride != 1 or x.shape[-1] != self.channels:
            x = nn.Conv(self.channels, (1, 1), s, use_bias=False, name="proj")(x)
        return nn.relu(x + y)


class ViewCNN(nn.Module):
    """``__call__(pixels [..., h, w, 4])`` -> (feature [..., feature_dim], logits [..., num_classes]); ``features``
    (method) returns the feature alone. RGB in [0, 1], depth in metres."""

    cfg: ViewCNNConfig = ViewCNNConfig()

    def setup(self):
        c = self.cfg
        self.stem = nn.Conv(c.channels[0], (3, 3), (2, 2), padding=1, name="stem")
        self.blocks = [BasicBlock(ch, 1 if i == 0 else 2, name=f"stage{i + 1}") for i, ch in enumerate(c.channels)]
        self.expand = nn.Conv(c.feature_dim, (1, 1), name="expand")
        self.head = nn.Dense(c.num_classes, name="head")

    def features(self, pixels):
        c = self.cfg
        lead, img = pixels.shape[:-3], pixels.shape[-3:]
        p = pixels.reshape((-1,) + img).astype(jnp.float32)
        p = jnp.concatenate([p[..., :3], jnp.minimum(p[..., 3:4], c.depth_clip)], -1)
        x = nn.relu(self.stem(normalize_rgbd(p, c.depth_scale)))
        x = nn.avg_pool(x, (2, 2), (2, 2))
        for block in self.blocks:
            x = block(x)
        x = nn.relu(self.expand(x)).mean((1, 2))
        return x.reshape(lead + (c.feature_dim,))

    def __call__(self, pixels):
        f = self.features(pixels)
        return f, self.head(f)


def flops(cfg: ViewCNNConfig = ViewCNNConfig(), size: int = 64) -> int:
    """Multiply-adds x 2 of ``features`` on one ``size`` x ``size`` view (convolutions only; the pooling and ReLUs are
    a few percent more)."""
    def conv(h, cin, cout, k):
        return 2 * h * h * cin * cout * k * k

    h = (size + 1) // 2
    total = conv(h, 4, cfg.channels[0], 3)
    h = (h + 1) // 2
    cin = cfg.channels[0]
    for i, ch in enumerate(cfg.channels):
        if i:
            h = (h + 1) // 2
        total += conv(h, cin, ch, 3) + conv(h, ch, ch, 3) + (conv(h, cin, ch, 1) if i or cin != ch else 0)
        cin = ch
    return total + conv(h, cin, cfg.feature_dim, 1)
