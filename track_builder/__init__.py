"""Track builder: track spec -> profile line -> sections -> smooth surface -> triangle mesh."""

__version__ = "0.1.0"
