"""Studies of a manager's uncertainty (floor: ``study``): noisy stock estimates and imperfect
harvests (:mod:`.noise`, issue 20), and a model that is wrong (:mod:`.robust`, issue 21).

May import from ``core``, ``strategies``, ``rl``, ``optimal``, ``utils`` and the rest of ``study``.
"""
