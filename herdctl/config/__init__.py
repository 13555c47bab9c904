"""herdctl's configuration: :mod:`herdctl.config.schema` holds the typed schemas (dataclasses, their
validation and their defaults, read from the ``conf/`` tree it finds), :mod:`herdctl.config.hydra` composes
that tree with Hydra and runs tasks and sweeps under ``@hydra.main``."""
