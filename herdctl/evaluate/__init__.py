"""Evaluation: the paper's protocol over controllers and drone counts, per-episode metrics, eval folders."""
