"""The physics of a crossing: the finite-element bridge, the road profile and the lumped vehicles."""
