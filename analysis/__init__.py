"""Post-processing tools shared by the studies."""
