"""Training and evaluation of the learned agents (DESIGN 5).

    configs.py    TrainConfig, named configs, key=value overrides (a leaf: no imports of the code it configures)
    data.py       NavData: houses, feature table, instruction-level splits, vocabulary (synthetic or real R2R)
    losses.py     IL cross-entropy, progress MSE, room CE, A2C, AuxRN's auxiliary terms
    train.py      TrainState, make_train_step (one jitted iteration, vmapped over seeds), train_and_evaluate
    setup.py      what a run is built from: check_config, make_agent, make_env, build_data (train re-exports them)
    dagger.py     DAgger's on-device aggregate of visited trajectories (forcing="dagger")
    pretrain_vln.py  vision-language pretraining on the pretraining houses (MLM, matching, action prediction)
    decode.py     decoding strategies by name: greedy, beam search, progress inference (+ options)
    evaluate.py   the one evaluator: any policy on a split, per instruction, official metrics, results files
    parallel.py   data parallelism: ("seed", "data") device mesh, batch / state shardings, multi-host notes
    checkpoint.py Orbax checkpoints (latest / best) + config and vocabulary JSON
    logger.py     metrics.jsonl + TensorBoard

The rollout every one of them uses is ``vlnjax.env.rollout``; the policy interface is ``vlnjax.agents.policy``.
"""
