"""The live engine: scheduler (audio clock, model worker, output tick) and its outputs."""
