"""The show: a config made into a running show with its outputs and controls
(`harness`), and its benchmark (`bench`)."""
