"""The step pipeline's stages, written once, and which loop composes them for a run."""
