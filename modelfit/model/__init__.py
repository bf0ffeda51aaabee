"""The model: the N-body active ladder (:mod:`.simulate`, compiled kernels in :mod:`._kernels`), the
particle on a rail and the coarse-grained mode (:mod:`.rail`), the paper's analytic results
(:mod:`.theory`) and sampling inside camera exposures (:mod:`.exposure`). Imports only
:mod:`hexbug_tracking`."""
