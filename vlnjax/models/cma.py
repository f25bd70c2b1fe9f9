"""Cross-Modal Attention agent (Krantz et al. 2020, VLN-CE), on the graph env's action spaces.

    S = BiLSTM word states;  V, D = visual and depth sets (below), projected: V' = relu(W_V V), D' = relu(W_D D)
    v = mean(V'), d = mean(D'), a_{t-1} = relu(W_a prev_action_feat)
    h_attn = GRU1([v, d, a_{t-1}], h_attn)
    s^ = Attn(S, h_attn),  v^ = Attn(V', s^),  d^ = Attn(D', s^)          (masked; cfg.attention, default general)
    h_2 = GRU2([s^, v^, d^, a_{t-1}, h_attn], h_2)
    low-level: logits = W_out h_2 (6 actions);  panoramic: logits_k = (W_q h_2)^T g(candidate_k) (+ STOP)
    value = W_c h_2; room head on h_2 ("ht"), v^ ("img") or both. Both GRU states start at zero.

Sources of V and D:
  features mode: V = the 36 panorama features; D = ``obs.pano_depth`` when given, otherwise the 36
      relative angle features (the graph env has no depth in features mode: D then tells the agent
      where each view points, which a low-level agent needs to turn toward the instruction).
  pixels mode, low-level: V = cells of an RGB CNN feature map of the current view, D = cells of a
      separate depth CNN's map (as VLN-CE's spatial RGB/depth encoders).
  pixels mode, panoramic: V / D = pooled RGB / depth CNN encodings of each candidate image (masked);
      candidates are scored on [rgb_k, depth_k, angle_k].
"""

from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp

from vlnjax.models import layers
from vlnjax.models.base import Agent, Ctx, Obs, StepOut
from vlnjax.models.configs import CMAConfig


class CMA(Agent):
    cfg: CMAConfig

    def setup(self):
        c, dt = self.cfg, self.cdtype
        self.setup_common(init_carry=False, pixel_encoder=False)
        if c.obs_mode == "pixels":
            spatial = c.action_space == "lowlevel"
            self.rgb_enc = layers.ConvEncoder(c.cnn_channels, c.cnn_strides, c.cnn_out, spatial, dt)
            self.depth_enc = layers.ConvEncoder(c.cnn_channels, c.cnn_strides, c.cnn_out, spatial, dt)
        self.v_proj = self.dense(c.img_proj)
        self.d_proj = self.dense(c.depth_proj)
        self.act_embed = self.dense(c.action_embed)
        self.gru1 = nn.GRUCell(c.hidden, dtype=dt)  # the GRU state (the carry) is in the compute dtype
        self.gru2 = nn.GRUCell(c.hidden, dtype=dt)
        self.s_attn = layers.Attention(c.attention, c.hidden, dt)
        self.v_attn = layers.Attention(c.attention, c.img_proj, dt)
        self.d_attn = layers.Attention(c.attention, c.depth_proj, dt)
        self.setup_action_head()

    def encode(self, tokens, train: bool = False):
        words, mask, _ = self.encode_words(tokens, train)
        b, h = tokens.shape[0], self.cfg.hidden
        carry = (jnp.zeros((b, h), self.cdtype), jnp.zeros((b, h), self.cdtype))
        return Ctx(words, mask, self.s_attn.project_keys(words) if self.s_attn.needs_projection else None), carry

    # pixels mode: separate RGB and depth CNNs
    def _rgbd(self, pixels):
        p = layers.normalize_rgbd(pixels, self.cfg.depth_scale)
        return self.rgb_enc(p[..., :3]), self.depth_enc(p[..., 3:])

    def candidate_raw(self, x, angle):
        if self.cfg.obs_mode == "pixels":
            rgb, depth = self._rgbd(x)
            return jnp.concatenate([rgb, depth, angle.astype(self.cdtype)], -1)
        return super().candidate_raw(x, angle)

    def visual_sets(self, obs: Obs):
        """(V [B, N, *], V mask or None, D [B, M, *], D mask or None)."""
        c = self.cfg
        if c.obs_mode == "features":
            v = self.need(obs, "pano_feat").astype(self.cdtype)
            d = obs.pano_depth if obs.pano_depth is not None else self.need(obs, "pano_angle")
            return v, None, d.astype(self.cdtype), None
        if c.action_space == "lowlevel":
            rgb, depth = self._rgbd(self.need(obs, "view_pixels"))  # [B, h', w', C]
            flat = lambda x: x.reshape(x.shape[0], -1, x.shape[-1])
            return flat(rgb), None, flat(depth), None
        rgb, depth = self._rgbd(self.need(obs, "cand_pixels"))  # [B, K, C]
        mask = self.need(obs, "cand_mask").astype(bool)
        return rgb, mask, depth, mask

    def step(self, carry, ctx: Ctx, obs: Obs, prev_action_feat, train: bool = False):
        c = self.cfg
        h_attn, h2 = carry
        v_set, v_mask, d_set, d_mask = self.visual_sets(obs)
        vp = self.dropout(nn.relu(self.v_proj(v_set)), train)
        dp = nn.relu(self.d_proj(d_set))
        v, d = layers.masked_pool(vp, v_mask), layers.masked_pool(dp, d_mask)
        a = nn.relu(self.act_embed(prev_action_feat))
        h_attn, _ = self.gru1(h_attn, jnp.concatenate([v, d, a], -1))
        s_hat, alpha = self.s_attn(h_attn, keys=ctx.words, values=ctx.words, mask=ctx.mask, projected_keys=ctx.keys)
        v_hat, _ = self.v_attn(s_hat, vp, mask=v_mask)
        d_hat, _ = self.d_attn(s_hat, dp, mask=d_mask)
        h2, _ = self.gru2(h2, jnp.concatenate([s_hat, v_hat, d_hat, a, h_attn], -1))
        x = self.dropout(h2, train)
        raw = mask = None
        if c.action_space == "panoramic" and c.obs_mode == "pixels":  # reuse the V and D encodings, not twice
            raw = jnp.concatenate([v_set, d_set, self.need(obs, "cand_angle").astype(self.cdtype)], -1)
            mask = v_mask
        out = StepOut(
            logits=self.action_logits(x, obs, raw, mask),
            value=self.value(h2),
            room_logits=self.room_logits(h2, v_hat, train),
            text_attn=alpha,
            state=h2,
        )
        return (h_attn, h2), out
