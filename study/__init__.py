"""pom-study: parallax occlusion mapping measured against a ray-traced ground truth."""

__version__ = "0.1.0"
