"""Model input/output. ``radsfm.io.colmap`` is the only module that touches pycolmap's model I/O."""
