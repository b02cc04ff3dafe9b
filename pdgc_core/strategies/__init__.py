"""Harvest strategies and how they are scored: the classical policies (CMort, CEsc,
precautionary) and the policy-spec table, grid tuning, and the one honest evaluator.

May import: ``core/``, ``utils/``. The policy-spec table names learned and optimal
policies only through lazy ``"module:attr"`` rows, resolved on first use.
"""
