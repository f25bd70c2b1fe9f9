"""Presentation, apart from the file formats: Markdown / JSON metric tables (``tables``), training curves
(``plots``), top-down maps of houses and trajectories (``maps``)."""
