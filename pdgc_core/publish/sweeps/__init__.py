"""The sweeps' summaries for readers, one module per kind of ``pdgc_core.study.sweeps``:
the table, the figure and every row of a sweep folder (``pdgc stability|noise|robust
--summarise``)."""
