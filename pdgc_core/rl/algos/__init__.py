"""Several DRL algorithms (PPO, SAC, TD3, TQC, RecurrentPPO), their saved agents and their tuning.

* ``registry``: the algorithms, their presets (frozen dataclasses) and the saved files' names;
  no torch.
* ``agent``: :class:`~pdgc_core.rl.algos.agent.AgentPolicy`, a saved agent of any algorithm
  as a batch policy (``agent:DIR``), loaded without unpickling.
* ``train``: :func:`~pdgc_core.rl.algos.train.train_agent` on the batched VecEnv.
* ``tune``: Optuna tuning on the task runner (``pdgc tune-agent``).

Part of the ``rl`` floor: may import ``utils/``, ``core/``, ``strategies/`` and the rest of ``rl/``.
"""
