"""The worlds: procedural R2R-like houses (``house``), named benchmarks with R2R-style splits (``dataset``),
all-pairs geodesics and next hops (``graph``), and the padded ``Houses`` / ``Episodes`` pytrees (``types``)."""
