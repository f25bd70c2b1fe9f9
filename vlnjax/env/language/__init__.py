"""Language: the template speaker that writes R2R-style instructions from reference paths (``speaker``), its
phrase lexicon and instruction generation for a dataset (``lexicon``), and the word-level tokenizer (``tokenizer``)."""
