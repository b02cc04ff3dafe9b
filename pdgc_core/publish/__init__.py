"""What the study hands to readers: figures (one module per chapter under ``plotting/``),
the list of outputs, the paper's macros, the provenance manifest, the manuscript, the
course book and ``reproduce`` (every notebook run headless).

May import: everything below it (``utils/``, ``core/``, ``strategies/``, ``rl/``,
``optimal/``, ``study/``). Nothing of the command line.
"""
