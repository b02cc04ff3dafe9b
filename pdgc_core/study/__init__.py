"""The study's experiments, as the notebooks run them: run profiles, tuned classical
policies, the agents of every training seed (as runner tasks), statistics across seeds,
the results table, the model tables, the stability analysis, the optimum's report and the
speed benchmark.

May import: ``utils/``, ``core/``, ``strategies/``, ``rl/``, ``optimal/``. Nothing of
publishing or the command line.
"""
