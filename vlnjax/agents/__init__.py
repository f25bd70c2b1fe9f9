"""Agents behind one policy interface (``policy``: init / act / commit; ``FlaxPolicy`` wraps the learned models of
``vlnjax.models``) and the non-learned navigators: ``baselines`` (random walk, shortest-path oracle)."""
