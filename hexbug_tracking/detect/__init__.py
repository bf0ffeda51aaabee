"""Ring detection and measurement on video frames.

:mod:`.rings` (what a ring looks like, the numpy reference measurement of one ring and its Hexbug),
:mod:`._numba` (the compiled kernel), :mod:`.measure` (every ring of a frame, engine switch),
:mod:`.first_frame` (finding every ring of an image with no prior knowledge, the marker colour).
"""
