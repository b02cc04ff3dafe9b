"""The resumable sweeps (floor: ``study``): one base (:mod:`.base`: the settings file, sealed
rows, their check, the task list, resume and loading) and three kinds on it: the stability
analysis of Sec. 4 (:mod:`.stability`), every strategy under measurement or implementation
error (:mod:`.noise`), and every strategy when the model is wrong (:mod:`.robust`).
:mod:`.convert` sealed the rows committed before the base existed.

May import from ``core``, ``strategies``, ``rl``, ``optimal``, ``utils`` and the rest of ``study``.
"""
