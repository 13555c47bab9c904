"""The package list, which pyproject.toml cannot say declaratively: herdctl's packages plus the folders of the
repository's top-level ``conf/``, shipped inside the wheel as ``herdctl/conf`` (pyproject.toml maps the folder
and names its files), so that an installed herdctl finds its configs (``herdctl.config.location.conf_dir``).
Everything else about the build is in pyproject.toml."""

from setuptools import find_namespace_packages, setup

CONF = ["herdctl.conf", *(f"herdctl.conf.{name}" for name in find_namespace_packages(where="conf"))]

setup(packages=[*find_namespace_packages(include=["herdctl", "herdctl.*"]), *CONF])
