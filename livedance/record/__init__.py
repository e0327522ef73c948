"""Rehearsal recording: crash-safe session folders, and reading them back."""
