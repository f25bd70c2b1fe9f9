"""The interactive web viewer (``python -m experiments.viewer``): explore a house, walk it yourself, replay an agent.

Pieces, each a module named for what it holds:

- ``scene``    house / episode -> the JSON the page draws (rooms, walls, objects, viewpoint graph, reference path)
- ``catalog``  the datasets and sources a server offers, and the validation of every id a request names
- ``views``    first-person views and panorama strips from the project's raycaster, cached, as PNG
- ``trace``    what a replay records per step without forking the rollout: a policy wrapper that adds the agent's
               per-step outputs (textual attention, memory graph) to its extras, an env wrapper recording the pose
- ``agents``   live agents (a trained checkpoint, tier 1, tier 3, the oracle; on the graph or on the MJX robot)
- ``replay``   replay JSON from a results file or a rollout, per-step official metrics, the walk-it-yourself state
- ``server``   the HTTP server (standard library ``ThreadingHTTPServer``) and its routes
- ``export``   a self-contained HTML replay and an animated GIF / MP4 of one episode
- ``static/``  the page: plain HTML, CSS and JavaScript (no build step, nothing fetched from the network)
"""
