"""groundstation/vision."""
