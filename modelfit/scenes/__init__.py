"""Synthetic recordings with exact ground truth: scene files (:mod:`.scene`, keys in
:mod:`hexbug_tracking.io.schema`), imaging effects (:mod:`.effects`), the renderer (:mod:`.render`),
the recording itself (:mod:`.recording`) and the H.264 writer (:mod:`.h264`). Imports
:mod:`hexbug_tracking` and :mod:`modelfit.model` only."""
