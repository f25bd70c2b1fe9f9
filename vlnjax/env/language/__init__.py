"""Language: the speakers that write R2R-style instructions from reference paths (``speaker``: v1 template, v2
grammar), its phrase lexicon and instruction generation for a dataset (``lexicon``), and the word-level tokenizer (``tokenizer``)."""
