"""Parameter sweeps and batches on Dask: sweep files (:mod:`.sweep`), the models they run
(:mod:`.registry`, tasks in :mod:`.tasks`), the resumable task runner (:mod:`.batch`), batches of
videos (:mod:`.videos`) and the paper's figures (:mod:`.report`). May import :mod:`modelfit.model`,
:mod:`modelfit.fit` and :mod:`modelfit.scenes`."""
