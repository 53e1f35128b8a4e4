"""``ringfence batch SPEC.toml``: Monte-Carlo experiments over seeds, maps and fault schedules.

A functional core and a thin shell, a module per concept: the spec as typed structs with
errors naming the file and field (:mod:`.spec`), its expansion into cases, each with its faults
drawn from its seed and the command that replays it (:mod:`.cases`), a case's row from its
summary and the append-only results file (:mod:`.results`), the statistics (:mod:`.stats`:
Wilson intervals, quantiles, worst cases), the report (:mod:`.report`: markdown and matplotlib
figures); the shell runs each case as its replay command in a process of its own, on a local
pool or a Dask cluster (:mod:`.runner`, :mod:`.pool`), with a progress bar (:mod:`.shell`).
"""
