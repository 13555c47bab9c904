"""herdctl's configuration: :mod:`herdctl.config.location` finds the ``conf/`` tree,
:mod:`herdctl.config.mapping` builds typed configs (frozen dataclasses) from composed mappings and checks
them, :mod:`herdctl.config.defaults` gives each schema its defaults from that tree's YAML,
:mod:`herdctl.config.schema` and :mod:`herdctl.config.cattle` hold the world's schemas, and
:mod:`herdctl.config.hydra` composes the tree with Hydra and runs tasks and sweeps under ``@hydra.main``."""
