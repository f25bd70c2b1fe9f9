"""vlnjax: JAX-native Vision-and-Language Navigation."""

__version__ = "0.1.0"
