"""Benchmarks that print figures (`livedance bench TARGET`): feature extraction and the
beat tracker (`features`), the model step (`model`), the running show (`engine`), the
stage (render/bench.py), and the dancer report (`dancer`, with `showtake`: takes played
through the show itself). Nothing at run time imports this package."""
