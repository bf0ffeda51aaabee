"""``hexbug bench``: what accuracy costs in time. The runner (:mod:`.run`, one process per benchmark
script of ``benchmarks/``), the machine stamp (:mod:`.machine`) and the report (:mod:`.report`).
May import every other part of the suite."""
