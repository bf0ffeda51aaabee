"""Reading and writing: frame sources (:mod:`.video`), the tracks table (:mod:`.tracks`) and its
metadata (:mod:`.metadata`), output files (:mod:`.files`), configuration keys (:mod:`.schema`) and the
source tree's bundled files (:mod:`.bundled`)."""
