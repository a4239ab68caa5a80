"""Problem files (maneuvers); installed as the package ``qpsteer.problems``."""
