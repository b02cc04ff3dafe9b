"""The fishery itself: the models as data, the one numba step kernel, the batched engine,
the random streams, the gymnasium environments, batched simulation, fixed points, the
memory guard and the saved-folder format (checksummed, all-or-nothing).

May import: ``utils/``. Nothing of strategies, learning, the study or publishing.
"""
