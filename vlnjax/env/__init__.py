"""Environments of vlnjax: the worlds (houses, datasets), what agents perceive and read, how they move.

    api.py        the environment API every environment implements (Observation, World, Instruction,
                  reset / step / teacher_action / labels / record) and the trajectory rule
    rollout.py    the one rollout: any policy in any environment as one lax.scan
    graph_nav/    the viewpoint-graph environment (R2R's panoramic and low-level action spaces)
    world/        procedural houses, datasets and splits, geodesics, the Houses / Episodes pytrees
    language/     the template speaker, its lexicon, the tokenizer
    perception/   the jittable raycaster (RGB-D + semantic views) and view features
    r2r/          real Room-to-Room file formats (connectivity, tasks, feature TSV, results) and the scorer
    metrics.py    the official R2R metrics, jittable and batched
    constants.py  room types, object classes, colours, panorama geometry, the 3 m success radius
"""
