"""The tier-1 instruction parser, by stage: ``subgoals`` (the output types), ``lexicon`` (word tables),
``speaker_words`` (the v2 speaker's tables as the parser reads them), ``normalise`` (typos, run-together words),
``rewrite`` (multi-word expressions -> canonical tokens; sentences that are no step dropped), ``chunker`` (tokens ->
units -> clauses -> noun phrases), ``fill`` (clauses -> sub-goals; ``parse``), ``arrays`` (padded slot arrays for jit)
and ``gold`` (hand-labelled sets and their scores). Callers import ``vlnjax.env.language.parser``."""
