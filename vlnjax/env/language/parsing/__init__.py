"""The tier-1 instruction parser, by stage: ``subgoals`` (the output types), ``lexicon`` (word tables), ``normalise``
(typos, run-together words), ``chunker`` (tokens -> units -> clauses -> noun phrases), ``fill`` (clauses ->
sub-goals; ``parse``), ``arrays`` (padded slot arrays for jit) and ``gold`` (hand-labelled sets and their scores).
Callers import ``vlnjax.env.language.parser``."""
