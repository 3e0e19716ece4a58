"""The benchmarks: the paper's experiments (:mod:`.paper`), the real-map suite (:mod:`.maps`) and their tables
(:mod:`.report`)."""
