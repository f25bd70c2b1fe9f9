"""Real Room-to-Room (R2R) files: readers, writers and the leaderboard scorer.

    common.py        R2RFormatError, JSON loading, split names
    connectivity.py  connectivity graphs -> Houses, R2RScans (ids <-> indices), export
    tasks.py         R2R_{split}.json -> R2RTasks (Episodes + instructions), write_tasks
    features_tsv.py  feature TSVs -> [H, V, 36, D]
    results.py       leaderboard results files (read / write / from trajectories)
    scoring.py       score_results: a results file with the official metrics

Presentation (Markdown / JSON metric tables) lives in ``vlnjax.report.tables``.

Formats (DESIGN 3.6):

* ``connectivity/{scan}_connectivity.json`` - a JSON list with one entry per viewpoint
  ``{image_id, pose[16], included, visible[N], unobstructed[N], height}``. ``pose`` is a row-major
  4x4 camera-to-world matrix; the position is ``(pose[3], pose[7], pose[11])``. Viewpoints with
  ``included: false`` are dropped (their ids are kept in :attr:`R2RScans.excluded`). An edge (i, j)
  needs both ends included and ``unobstructed`` true. The graph is undirected, so ``unobstructed`` must be
  symmetric between included viewpoints: the official Matterport3D/R2R loader asserts
  ``unobstructed[j][i]`` for every true ``unobstructed[i][j]``, and so do we (an ``R2RFormatError`` naming
  the file, both viewpoints and entries). ``allow_asymmetric=True`` (``--allow-asymmetric``) accepts a
  one-sided entry as an edge and reports how many it accepted.
  The weight is the 3-D Euclidean distance of the two positions (computed in float64, stored float32).
  Required fields: ``image_id``, ``pose``, ``included``, ``unobstructed``; ``visible`` and ``height``
  are validated when present but not needed.
* ``R2R_{split}.json`` - a list of ``{distance, scan, path_id, path, heading, instructions}``;
  ``instr_id = f"{path_id}_{k}"``. A one-node ``path`` (the test-split form: start only) means the goal
  is unknown, unless ``distance`` is given and is 0 (a trivial start == goal episode). Such episodes get
  ``goal = -1``, ``distance = nan`` and ``goal_known = False`` and are excluded from metrics (reported).
* Features TSV - tab-separated ``scanId, viewpointId, image_w, image_h, vfov, features`` with
  ``features = base64(float32 [36, D])``, read into a ``[H, V, 36, D]`` table aligned with the houses.
  (HDF5 is not supported: h5py is not a dependency of this project.)
* Results (leaderboard) JSON - ``[{"instr_id": str, "trajectory": [[viewpoint_id, heading, elevation], ...]}]``.

Headings are radians clockwise from +y (the heading from a to b is ``atan2(dx, dy)``); elevation is
radians above the horizon.

Everything that reads a file raises :class:`R2RFormatError` (a ``ValueError``) naming the file, the
entry, the field and the offending value.
"""

# ruff: noqa: F401  (the package API: re-exports)
from vlnjax.env.r2r.common import R2RFormatError, split_name
from vlnjax.env.r2r.connectivity import (
    R2RScans,
    ScanGraph,
    build_graph_houses,
    connectivity_files,
    export_connectivity,
    load_connectivity,
    read_connectivity_file,
)
from vlnjax.env.r2r.features_tsv import (
    TSV_FIELDS,
    read_features_tsv,
    write_features_tsv,
)
from vlnjax.env.r2r.results import (
    Trajectory,
    read_results,
    shortest_path_results,
    trajectories_to_results,
    write_results,
)
from vlnjax.env.r2r.scoring import score_results
from vlnjax.env.r2r.tasks import (
    R2RTasks,
    check_task_files,
    load_r2r,
    load_tasks,
    task_scans,
    write_tasks,
)
