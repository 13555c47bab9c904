"""Evaluation: ``herdctl eval``, one controller through the paper's protocol (:mod:`herdctl.protocol`),
written to an evaluation folder (the files of :mod:`herdctl.tracking.formats`)."""
