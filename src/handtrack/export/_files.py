"""What every exporter shares: the default frame rate."""

#: The frame rate taken when neither the poses nor the caller give one, fps.
DEFAULT_FPS = 30.0
