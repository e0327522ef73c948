"""livedance: a real-time music-to-dance engine (FACT) with OSC and projection outputs."""

__version__ = "0.1.0"
