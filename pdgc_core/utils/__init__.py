"""The ground floor: small helpers every other folder may use.

Integer checks, all-or-nothing file writes, lazy ``"module:attr"`` references, progress
bars, the resumable task runner and the project's paths.

May import: nothing of ``pdgc_core`` outside ``utils/``.
"""
