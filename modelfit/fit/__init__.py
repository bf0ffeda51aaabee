"""Fitting the model to tracks: the direct estimate from the equations of motion (:mod:`.direct`, its
kernels in :mod:`._kernels`, gaps in :mod:`.gaps`), step 2 through the simulator (:mod:`.indirect`),
both steps and FIT.json (:mod:`.pipeline`), a fitted parameter or why there is none
(:mod:`.estimate`), and the experiment-vs-model figures (:mod:`.compare`). Imports
:mod:`hexbug_tracking` and :mod:`modelfit.model` only."""
