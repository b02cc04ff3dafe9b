"""Several DRL algorithms (PPO, SAC, TD3, TQC, RecurrentPPO), their saved agents and their tuning.

* ``registry``: the algorithms, their presets (frozen dataclasses) and the saved files' names;
  no torch.
* ``agent``: :class:`~pdgc_core.rl.algos.agent.AgentPolicy`, the one actor class and folder
  format of every algorithm (``agent:DIR``, ``ppo:DIR``), loaded without unpickling; it
  reads the first PPO format (the shipped agents) too.
* ``models``: each algorithm's SB3 model on the batched VecEnv and its actor as a policy (trained
  by :func:`~pdgc_core.rl.train.train`, the one loop for every algorithm).
* ``settings``: :class:`~pdgc_core.rl.algos.settings.TrainSettings`, what a training run of
  any algorithm is made with (its fields make ``pdgc train``'s flags); no torch.
* ``tune``: Optuna tuning on the task runner (``pdgc tune-agent``).

Part of the ``rl`` floor: may import ``utils/``, ``core/``, ``strategies/`` and the rest of ``rl/``.
"""
