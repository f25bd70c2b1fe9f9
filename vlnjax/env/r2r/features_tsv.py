"""Precomputed view features as a TSV (``scanId, viewpointId, image_w, image_h, vfov, features``; features =
base64 float32 [36, D]), read into a ``[H, V, 36, D]`` table aligned with the houses."""

from __future__ import annotations

import base64
import binascii
import csv
import os
import sys

import numpy as np

from vlnjax import fileio
from vlnjax.env import constants as C
from vlnjax.env.r2r.common import (
    R2RFormatError,
    _listing,
)
from vlnjax.env.r2r.connectivity import R2RScans

TSV_FIELDS = ("scanId", "viewpointId", "image_w", "image_h", "vfov", "features")

# ----------------------------------------------------------------------------- features TSV


def _raise_csv_limit() -> None:
    limit = sys.maxsize
    while True:
        try:
            csv.field_size_limit(limit)
            return
        except OverflowError:
            limit //= 10


def read_features_tsv(
    path: str | os.PathLike,
    scans: R2RScans,
    *,
    max_viewpoints: int | None = None,
    missing: str = "error",
    num_views: int = C.NUM_VIEWS,
    feature_dim: int | None = None,
    dtype=np.float32,
) -> tuple[np.ndarray, dict]:
    """Read a features TSV into ``[H, V, num_views, D]`` aligned with ``scans`` (padded nodes zero).

    Rows of scans/viewpoints not loaded are skipped and counted. Loaded viewpoints without a row raise
    (naming them) unless ``missing="zero"``, which zero-fills and lists them in the report.
    Returns ``(features, report)`` with report keys ``rows``, ``used``, ``skipped``, ``missing``, ``dim``.
    """
    if missing not in ("error", "zero"):
        raise ValueError(f"missing must be 'error' or 'zero', got {missing!r}")
    path = fileio.require_file(path, "features TSV", error=R2RFormatError)
    v_pad = max(scans.num_viewpoints) if max_viewpoints is None else int(max_viewpoints)
    if v_pad < max(scans.num_viewpoints):
        raise ValueError(f"max_viewpoints={v_pad} is smaller than the largest scan ({max(scans.num_viewpoints)})")
    _raise_csv_limit()
    feats: np.ndarray | None = None
    dim = feature_dim
    filled = np.zeros((len(scans.scans), v_pad), bool)
    rows = used = 0
    skipped: list[tuple[str, str]] = []
    line_no = 0
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f, delimiter="\t")
            for line_no, row in enumerate(reader, 1):
                if not row:
                    continue
                if line_no == 1 and row[:2] == list(TSV_FIELDS[:2]):
                    continue  # a header line
                rows += 1
                where = f"{path}: line {line_no}"
                if len(row) != len(TSV_FIELDS):
                    raise R2RFormatError(
                        f"{where}: expected {len(TSV_FIELDS)} tab-separated columns {', '.join(TSV_FIELDS)}, got {len(row)}"
                    )
                scan, vp = row[0], row[1]
                where = f"{path}: line {line_no} (scanId {scan!r}, viewpointId {vp!r})"
                key = (scan, vp)
                if key not in scans.index:
                    skipped.append(key)
                    continue
                h, v = scans.index[key]
                if filled[h, v]:
                    raise R2RFormatError(f"{where}: duplicate row for this viewpoint")
                try:
                    raw = base64.b64decode(row[5], validate=True)
                except (binascii.Error, ValueError) as e:
                    raise R2RFormatError(f"{where}: field 'features': not valid base64 ({e})") from None
                if len(raw) % (4 * num_views):
                    raise R2RFormatError(
                        f"{where}: field 'features': {len(raw)} bytes is not float32 [{num_views}, D] for any D"
                    )
                d = len(raw) // (4 * num_views)
                if dim is None:
                    dim = d
                if d != dim:
                    raise R2RFormatError(f"{where}: field 'features': feature size D={d}, expected D={dim} (as earlier rows)")
                if feats is None:
                    feats = np.zeros((len(scans.scans), v_pad, num_views, dim), dtype)
                feats[h, v] = np.frombuffer(raw, dtype="<f4").reshape(num_views, dim)
                filled[h, v] = True
                used += 1
    except UnicodeDecodeError as e:  # a bad byte anywhere: name the file and about where
        raise R2RFormatError(f"{path}: after line {line_no}: features TSV is not UTF-8 text ({e.reason})") from None
    except csv.Error as e:  # e.g. a NUL byte
        raise R2RFormatError(f"{path}: line {line_no + 1}: not a valid tab-separated line ({e})") from None
    if dim is None:
        raise R2RFormatError(f"{path}: no row matches a loaded viewpoint ({rows} rows read), so D is unknown")
    if feats is None:
        feats = np.zeros((len(scans.scans), v_pad, num_views, dim), dtype)
    miss = [(s, vp) for h, s in enumerate(scans.scans) for v, vp in enumerate(scans.viewpoint_ids[h]) if not filled[h, v]]
    if miss and missing == "error":
        raise R2RFormatError(
            f"{path}: {len(miss)} loaded viewpoint(s) have no features row: "
            + _listing([f"{s}/{vp}" for s, vp in miss])
            + " (pass missing='zero' to zero-fill them)"
        )
    report = {"rows": rows, "used": used, "skipped": skipped, "missing": miss, "dim": dim}
    return feats, report


def write_features_tsv(
    path: str | os.PathLike,
    features: np.ndarray,
    scans: R2RScans,
    *,
    image_w: int = 640,
    image_h: int = 480,
    vfov: float = 60.0,
) -> int:
    """Write ``[H, V, views, D]`` features of the real viewpoints as a TSV (no header). Returns rows written."""
    feats = np.asarray(features)
    if feats.ndim != 4 or feats.shape[0] != len(scans.scans):
        raise ValueError(f"features must be [H={len(scans.scans)}, V, views, D], got shape {feats.shape}")
    n = 0
    with fileio.atomic_open(path, "w", "features TSV", newline="") as f:
        w = csv.writer(f, delimiter="\t", lineterminator="\n")
        for h, scan in enumerate(scans.scans):
            for v, vp in enumerate(scans.viewpoint_ids[h]):
                blob = base64.b64encode(np.ascontiguousarray(feats[h, v], dtype="<f4").tobytes()).decode("ascii")
                w.writerow([scan, vp, image_w, image_h, vfov, blob])
                n += 1
    return n
