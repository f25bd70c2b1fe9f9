"""Training and evaluation of the learned agents (DESIGN 5).

    data.py       NavData: houses, feature table, instruction-level splits, vocabulary (synthetic or real R2R)
    configs.py    TrainConfig, named configs, key=value overrides
    rollout.py    the one lax.scan rollout shared by every model, trainer and evaluator
    losses.py     IL cross-entropy, progress MSE, room CE, A2C
    decode.py     decoding strategies by name: greedy, beam search, progress inference (+ options)
    evaluate.py   batched evaluation over a split, R2R metrics, leaderboard results files
    train.py      TrainState, make_train_step (one jitted iteration, vmapped over seeds), train_and_evaluate
    parallel.py   data parallelism: ("seed", "data") device mesh, batch / state shardings, multi-host notes
    checkpoint.py Orbax checkpoints (latest / best) + config and vocabulary JSON
    logger.py     metrics.jsonl + TensorBoard
"""
