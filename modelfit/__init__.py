"""Model side of the active-ladder suite.

Modules (imported on demand, so that ``hexbug --help`` stays fast):
``simulate`` (N-body ladder), ``rail`` (particle on a rail, coarse-grained mode), ``theory``
(analytic predictions, corrected normal form), ``fit`` / ``fit_direct`` / ``fit_indirect``
(Pi and D with intervals), ``compare`` (experiment vs model figures), ``scene`` / ``render`` /
``effects`` / ``recording`` (synthetic recordings), ``sweep`` / ``batch`` / ``report`` (Dask sweeps,
the paper's figures), ``bench`` (what accuracy costs in time), ``cli`` (the ``hexbug`` command).
"""

__all__: list[str] = []
