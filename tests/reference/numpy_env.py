"""A plain NumPy/Python implementation of the panoramic graph environment, one episode at a time.

It is the reference the jitted environment is tested and benchmarked against: the same rules
(nav.py) written the obvious way, with Python control flow per agent and per step.
"""

from __future__ import annotations

import math

import numpy as np

from vlnjax.env import constants as C

TWO_PI = 2 * math.pi


class NumpyNavEnv:
    def __init__(self, houses, features=None, max_steps: int = 15):
        self.h = {k: np.asarray(getattr(houses, k)) for k in ("vp_pos", "nbr", "nbr_mask")}
        self.features = None if features is None else np.asarray(features)
        self.max_steps = max_steps
        self.k = self.h["nbr"].shape[2]

    def reset(self, house: int, start: int, goal: int, heading: float):
        return {"house": house, "node": start, "goal": goal, "heading": heading % TWO_PI, "t": 0,
                "done": False, "stopped": False}

    def step(self, s, action: int):
        if s["done"]:
            return s
        s = dict(s)
        h, n = s["house"], s["node"]
        if action >= self.k:
            s["stopped"] = True
        elif self.h["nbr_mask"][h, n, action]:
            m = int(self.h["nbr"][h, n, action])
            p0, p1 = self.h["vp_pos"][h, n], self.h["vp_pos"][h, m]
            s["heading"] = math.atan2(p1[0] - p0[0], p1[1] - p0[1]) % TWO_PI
            s["node"] = m
        s["t"] += 1
        s["done"] = s["stopped"] or s["t"] >= self.max_steps
        return s

    def valid_actions(self, s):
        return [k for k in range(self.k) if self.h["nbr_mask"][s["house"], s["node"], k]]

    def candidates(self, s):
        """[K, F] features of the views containing each neighbour and [K, 128] angle features."""
        h, n = s["house"], s["node"]
        feats = np.zeros((self.k, self.features.shape[-1]), self.features.dtype)
        angles = np.zeros((self.k, C.ANGLE_FEATURE_SIZE), np.float32)
        p0 = self.h["vp_pos"][h, n]
        for k in range(self.k):
            m = int(self.h["nbr"][h, n, k])
            d = self.h["vp_pos"][h, m] - p0
            hd = math.atan2(d[0], d[1]) % TWO_PI
            el = math.atan2(d[2], max(math.hypot(d[0], d[1]), 1e-6))
            hbin = int(round(hd / math.radians(C.HEADING_STEP))) % C.NUM_HEADINGS
            ebin = min(max(int(round(el / math.radians(C.HEADING_STEP))) + 1, 0), C.NUM_ELEVATIONS - 1)
            feats[k] = self.features[h, n, ebin * C.NUM_HEADINGS + hbin]
            rel = math.remainder(hd - s["heading"], TWO_PI)
            angles[k] = np.tile([math.sin(rel), math.cos(rel), math.sin(el), math.cos(el)], C.ANGLE_FEATURE_SIZE // 4)
        return feats, angles
