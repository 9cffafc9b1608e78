"""cspace."""
