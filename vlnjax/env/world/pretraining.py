"""The pretraining house split of the tier-3 encoder: houses outside every VLN split.

The VLN benchmarks (``dataset.CONFIGS``) generate house ``i`` of a split from the seed ``(cfg.seed, code, i)``
(``dataset.house_seeds``). Pretraining houses use ``(PRETRAIN_TAG, seed, part, i)`` with a tag above 2**32, so
their SeedSequence entropy words can never equal those of a VLN seed with ``cfg.seed < 2**32`` (SeedSequence pads
short entropy with zeros, so tuples of different length *can* collide; the check below compares the generator
states, not the tuples). ``check_disjoint`` proves it twice: no pretraining seed's generator state equals that of
any house of the given VLN configs, and no pretraining house's floor plan equals any house of the given built
datasets (content fingerprints). The split has two parts: ``train`` (the encoder learns on them) and ``heldout``
(retrieval / zero-shot accuracy is measured on them).
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Iterable

import numpy as np
from tqdm import tqdm

from vlnjax.env import constants as C
from vlnjax.env.world import dataset as D
from vlnjax.env.world import house as house_lib
from vlnjax.env.world.types import Houses

PRETRAIN_TAG = 0xC11B_5EED_0000  # > 2**32: two entropy words no VLN seed (cfg.seed < 2**32) starts with
PARTS = {"train": 0, "heldout": 1}


class SplitOverlapError(ValueError):
    """A pretraining house coincides with a VLN house (same generator state or the same floor plan)."""


@dataclasses.dataclass(frozen=True)
class PretrainConfig:
    seed: int = 0
    train_houses: int = 24
    heldout_houses: int = 6
    house: house_lib.HouseConfig = house_lib.HouseConfig()
    appearance: str = "v1"  # world.appearance version of the houses

    def __post_init__(self):
        if self.train_houses < 1 or self.heldout_houses < 1:
            raise ValueError(f"PretrainConfig: train_houses and heldout_houses must be >= 1, got "
                             f"{self.train_houses}, {self.heldout_houses}")
        if self.appearance not in C.APPEARANCES:
            raise ValueError(f"PretrainConfig.appearance must be one of {list(C.APPEARANCES)}, got {self.appearance!r}")
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"PretrainConfig.seed must be in [0, 2**32), got {self.seed}")


def house_seeds(cfg: PretrainConfig) -> list[tuple[str, tuple[int, ...]]]:
    """(part, generator seed) of every pretraining house, train first."""
    counts = {"train": cfg.train_houses, "heldout": cfg.heldout_houses}
    return [(p, (PRETRAIN_TAG, cfg.seed, PARTS[p], i)) for p, c in counts.items() for i in range(c)]


def seed_state(seed) -> tuple[int, ...]:
    """The generator state a seed gives (what two seeds must differ in to give different houses)."""
    return tuple(int(x) for x in np.random.SeedSequence(seed).generate_state(8))


def fingerprint(room_box, obj_pos, vp_pos) -> str:
    """Content hash of one house's floor plan, objects and viewpoints (padded rows of zeros ignored)."""
    parts = []
    for a in (room_box, obj_pos, vp_pos):
        a = np.round(np.asarray(a, np.float64), 3)
        a = a[np.any(a != 0, axis=-1)]
        parts.append(a.tobytes())
    return hashlib.sha256(b"|".join(parts)).hexdigest()


def house_fingerprints(houses: Houses) -> list[str]:
    return [fingerprint(np.asarray(houses.room_box)[h][np.asarray(houses.room_mask)[h]],
                        np.asarray(houses.obj_pos)[h][np.asarray(houses.obj_mask)[h]],
                        np.asarray(houses.vp_pos)[h][np.asarray(houses.vp_mask)[h]])
            for h in range(houses.num_houses)]


def check_disjoint(cfg: PretrainConfig, vln_configs: Iterable[D.DatasetConfig] | None = None,
                   pretrain_houses: Houses | None = None, datasets: Iterable = ()) -> None:
    """Raise ``SplitOverlapError`` if a pretraining seed gives the generator state of a house of any of
    ``vln_configs`` (default every named benchmark in ``dataset.CONFIGS``), or if one of ``pretrain_houses`` has the
    floor plan of a house of one of ``datasets`` (built ``dataset.Dataset`` objects)."""
    vln_configs = list(D.CONFIGS.values()) if vln_configs is None else list(vln_configs)
    ours = {seed_state(s): s for _, s in house_seeds(cfg)}
    for vc in vln_configs:
        for split, s in D.house_seeds(vc):
            if seed_state(s) in ours:
                raise SplitOverlapError(f"pretraining house seed {ours[seed_state(s)]} gives the generator state of "
                                        f"{vc.name!r} {split} house seed {s}")
    if pretrain_houses is not None:
        mine = {f: i for i, f in enumerate(house_fingerprints(pretrain_houses))}
        for ds in datasets:
            for h, f in enumerate(house_fingerprints(ds.houses)):
                if f in mine:
                    raise SplitOverlapError(f"pretraining house {mine[f]} has the floor plan of {ds.config.name!r} "
                                            f"house {h} ({ds.house_split[h]})")


def check_disjoint_generated(pretrain_houses: Houses, vln_configs: Iterable[D.DatasetConfig],
                             progress: bool = False) -> int:
    """Content check without building datasets: generate the raw houses of ``vln_configs`` (floor plans only, no
    episodes / features) and raise ``SplitOverlapError`` if any has a pretraining house's fingerprint. Returns the
    number of VLN houses compared."""
    mine = {f: i for i, f in enumerate(house_fingerprints(pretrain_houses))}
    n = 0
    for vc in vln_configs:
        seeds = D.house_seeds(vc)
        for split, s in tqdm(seeds, desc=f"check vs {vc.name}", unit="house", leave=False, disable=not progress):
            raw = house_lib.generate_house(s, vc.house, vc.appearance)
            f = fingerprint(raw.room_box, raw.obj_pos, raw.vp_pos)
            n += 1
            if f in mine:
                raise SplitOverlapError(f"pretraining house {mine[f]} has the floor plan of {vc.name!r} {split} "
                                        f"house seed {s}")
    return n


@dataclasses.dataclass
class PretrainHouses:
    config: PretrainConfig
    houses: Houses  # NumPy leaves, every part stacked (train first)
    part: np.ndarray  # [H] str: train / heldout

    def ids(self, part: str) -> np.ndarray:
        if part not in PARTS:
            raise KeyError(f"unknown pretraining part {part!r}; have {sorted(PARTS)}")
        return np.nonzero(self.part == part)[0]


def build(cfg: PretrainConfig = PretrainConfig(), progress: bool = False) -> PretrainHouses:
    """Generate the pretraining houses after checking their seeds against every named VLN benchmark."""
    check_disjoint(cfg)
    seeds = house_seeds(cfg)
    it = tqdm(seeds, desc="pretraining houses", unit="house", leave=False) if progress else seeds
    raws = [house_lib.generate_house(s, cfg.house, cfg.appearance) for _, s in it]
    return PretrainHouses(cfg, house_lib.pad_houses(raws), np.array([p for p, _ in seeds]))
