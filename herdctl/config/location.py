"""Where the ``conf/`` tree is: a user's own (``HERDCTL_CONF_DIR`` or ``herdctl --config-dir``), else
herdctl's own (inside the installed package, or beside it in a source checkout)."""

from __future__ import annotations

import os
from pathlib import Path

from herdctl.errors import ConfigError

# The user's own conf/ tree; ``herdctl --config-dir DIR`` sets it for its process and the jobs that starts.
CONF_ENV_VAR = "HERDCTL_CONF_DIR"
# Where the wheel ships conf/ inside the package (pyproject.toml's package-dir maps the repository's
# top-level conf/ there; setup.py lists its folders).
PACKAGED_CONF = "conf"


def conf_dir() -> Path:
    """The ``conf/`` tree every command composes: ``$HERDCTL_CONF_DIR``, a user's own tree (``herdctl
    --config-dir DIR`` sets it, so the option wins over a variable already set, and sweeps' jobs in other
    processes read the same tree), else herdctl's own (:func:`herdctl_conf_dir`)."""
    override = os.environ.get(CONF_ENV_VAR)
    if not override:
        return herdctl_conf_dir()
    path = Path(override)
    if not (path / "config.yaml").is_file():
        raise ConfigError(
            f"{CONF_ENV_VAR}={override} has no config.yaml: set it (or --config-dir) to a conf/ tree"
        )
    return path


def herdctl_conf_dir() -> Path:
    """herdctl's own ``conf/`` tree, the first of: ``herdctl/conf`` inside the installed package (the copy a
    wheel or ``pip install .`` ships, found through importlib.resources), and the repository's top-level
    ``conf/`` beside the ``herdctl`` package of a source checkout. The schemas' defaults come from here,
    whichever tree a user composes (:func:`herdctl.config.defaults.conf_defaults`)."""
    from importlib import resources

    packaged = resources.files("herdctl") / PACKAGED_CONF
    candidates = [
        packaged if isinstance(packaged, Path) else None,
        Path(__file__).resolve().parents[2] / "conf",
    ]
    for path in candidates:
        if path is not None and (path / "config.yaml").is_file():
            return path
    looked = ", ".join(str(p) for p in candidates if p is not None)
    raise ConfigError(f"no conf/ tree with a config.yaml in {looked}: set {CONF_ENV_VAR} or --config-dir")


def use_conf_dir(path: Path) -> Path:
    """Make ``path`` the ``conf/`` tree of this process and of the processes it starts (what
    ``herdctl --config-dir`` does); a folder with no ``config.yaml`` is refused by name."""
    path = path.expanduser().resolve()
    if not (path / "config.yaml").is_file():
        raise ConfigError(f"--config-dir {path} has no config.yaml: allowed a conf/ tree like herdctl's own")
    os.environ[CONF_ENV_VAR] = str(path)
    return path
