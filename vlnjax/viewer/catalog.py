"""What a viewer server offers (datasets, their splits / houses / episodes) and the validation of every request id.

Every value a request carries goes through one of the ``Catalog`` / ``parse_*`` functions below before it indexes
anything: unknown names and out-of-range indices raise ``RequestError`` (the server answers it as a 4xx JSON
``{"error": message}``), so no request reaches an array index, a file or a traceback unchecked. Datasets are the
synthetic configs named on the command line (built on first use through ``vlnjax.train.data.from_synthetic``, which
caches them) plus the data a checkpoint was trained on (its own ``NavData``, so token ids match its vocabulary).
"""

from __future__ import annotations

import dataclasses
import math
import re
import threading
from typing import Callable, Optional

import jax
import jax.numpy as jnp

from vlnjax.env.perception import render as render_lib
from vlnjax.viewer import scene

MAX_PATH = 256  # viewpoints in a walked path (a request longer than this is refused)
_INT = re.compile(r"^[0-9]{1,7}$")
_ID = re.compile(r"^[A-Za-z0-9_.:\-]{1,200}$")


class RequestError(ValueError):
    """A bad request: ``status`` (400 malformed, 404 unknown id, 409 not available here) and a message for the page."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


def parse_int(name: str, text: Optional[str], lo: int, hi: int) -> int:
    """An integer parameter in [lo, hi)."""
    if text is None:
        raise RequestError(400, f"missing parameter {name!r}")
    if not _INT.match(text):
        raise RequestError(400, f"parameter {name}={text[:40]!r} is not a non-negative integer")
    v = int(text)
    if not lo <= v < hi:
        raise RequestError(404, f"{name}={v} is out of range [{lo}, {hi})")
    return v


def parse_float(name: str, text: Optional[str], lo: float, hi: float, default: Optional[float] = None) -> float:
    if text is None:
        if default is None:
            raise RequestError(400, f"missing parameter {name!r}")
        return default
    try:
        v = float(text[:40])
    except ValueError:
        raise RequestError(400, f"parameter {name}={text[:40]!r} is not a number") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise RequestError(400, f"parameter {name}={text[:40]!r} must be a finite number in [{lo:g}, {hi:g}]")
    return v


def parse_choice(name: str, text: Optional[str], choices, default: Optional[str] = None) -> str:
    if text is None and default is not None:
        return default
    if text not in choices:
        shown = "none" if text is None else repr(text[:40])
        raise RequestError(400, f"parameter {name}={shown} must be one of {', '.join(choices)}")
    return text


def parse_id(name: str, text: Optional[str]) -> str:
    if text is None:
        raise RequestError(400, f"missing parameter {name!r}")
    if not _ID.match(text):
        raise RequestError(404, f"unknown {name} {text[:60]!r}")
    return text


@dataclasses.dataclass
class Dataset:
    """One dataset the server offers: its NavData and what is derived from it once (device copies, lookups)."""

    name: str
    data: object  # vlnjax.train.data.NavData
    texts: dict  # split -> [M] instruction texts
    rows: dict  # split -> {instr_id: row}
    houses_dev: object  # device Houses (metrics)
    scene_dev: object  # device render.Scene (views)

    @staticmethod
    def of(name: str, data) -> "Dataset":
        texts = {s: scene.split_texts(data, s) for s in data.splits}
        rows = {s: {iid: i for i, iid in enumerate(sp.instr_ids)} for s, sp in data.splits.items()}
        hd = jax.tree_util.tree_map(jnp.asarray, data.houses)
        return Dataset(name, data, texts, rows, hd, render_lib.scene_of(hd))

    @property
    def houses(self):
        return self.data.houses

    def split(self, name: Optional[str]) -> str:
        if name is None:
            raise RequestError(400, "missing parameter 'split'")
        if name not in self.data.splits:
            raise RequestError(404, f"unknown split {name[:40]!r} of dataset {self.name!r}; it has "
                                    f"{', '.join(self.data.splits)}")
        return name

    def house(self, text: Optional[str]) -> int:
        return parse_int("house", text, 0, self.houses.vp_mask.shape[0])

    def node(self, h: int, text: Optional[str], name: str = "node") -> int:
        return parse_int(name, text, 0, scene.num_viewpoints(self.houses, h))

    def row(self, split: str, instr_id: Optional[str]) -> int:
        iid = parse_id("episode", instr_id)
        r = self.rows[split].get(iid)
        if r is None:
            raise RequestError(404, f"unknown episode {iid!r} in {self.name}/{split} (instr_ids look like "
                                    f"{next(iter(self.rows[split]), '?')!r})")
        return r

    def find(self, instr_id: str) -> tuple[str, int]:
        """(split, row) of an instr_id in any split (the CLI's ``--export DIR EPISODE``)."""
        hits = [(s, r[instr_id]) for s, r in self.rows.items() if instr_id in r]
        if not hits:
            raise RequestError(404, f"unknown episode {instr_id!r}: no split of dataset {self.name!r} has this "
                                    f"instr_id (e.g. {next(iter(next(iter(self.rows.values()))), '?')!r})")
        if len(hits) > 1:
            raise RequestError(400, f"episode {instr_id!r} is in several splits of {self.name!r}: "
                                    f"{', '.join(s for s, _ in hits)}")
        return hits[0]

    def path(self, h: int, text: Optional[str]) -> list[int]:
        """A comma-separated list of viewpoint indices of house ``h`` (each validated)."""
        if not text:
            raise RequestError(400, "missing parameter 'path' (comma-separated viewpoint indices)")
        parts = text.split(",")
        if len(parts) > MAX_PATH:
            raise RequestError(400, f"path has {len(parts)} viewpoints; at most {MAX_PATH}")
        return [self.node(h, p, "path entry") for p in parts]


class Catalog:
    """The datasets a server offers, by name; ``builders`` build one on first use (thread-safe, once)."""

    def __init__(self, names, builders: Optional[dict[str, Callable]] = None, preloaded: Optional[dict] = None):
        self.names = list(dict.fromkeys(list(names) + list(preloaded or {})))
        self._builders = dict(builders or {})
        self._loaded: dict[str, Dataset] = {}
        self._lock = threading.Lock()
        for name, data in (preloaded or {}).items():
            self._loaded[name] = Dataset.of(name, data)

    def loaded(self, name: str) -> bool:
        return name in self._loaded

    def get(self, name: Optional[str]) -> Dataset:
        if name is None:
            raise RequestError(400, "missing parameter 'dataset'")
        if name not in self.names:
            raise RequestError(404, f"unknown dataset {name[:40]!r}; this server offers {', '.join(self.names)}")
        with self._lock:
            if name not in self._loaded:
                build = self._builders.get(name)
                if build is None:
                    from vlnjax.train import data as data_lib
                    build = lambda n=name: data_lib.from_synthetic(n)  # noqa: E731
                self._loaded[name] = Dataset.of(name, build())
            return self._loaded[name]
