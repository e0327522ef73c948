"""Training FACT: paired data, window sampling, normalisation, the training loop."""
