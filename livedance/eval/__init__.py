"""Evaluation: the paper's dance metrics (FID_k, FID_g, Dist_k, Dist_g, BeatAlign)."""
