"""Everything herdctl does with Hydra: composing the ``conf/`` tree, its groups, and running tasks under
``@hydra.main`` (run folders, ``--cfg``, ``-m`` multirun and launchers).

Every command but ``train`` composes with Hydra's compose API (:func:`compose`); the result is checked by the
dataclass schemas of :mod:`herdctl.config.schema`, so that an unknown key, a wrong type or a value out of
range is one clear error.

Hydra's compose API makes one config and no run folder, so ``herdctl train`` hands its arguments to a real
``@hydra.main`` entry instead (:func:`run_hydra`). Before Hydra creates any folder, every override is
composed and validated once with the compose API, so that a bad key or value is one clear error and leaves
no half-made run folder behind. A task that still fails inside a job (a combination only a sweep makes) has
its job folder removed unless the task wrote something worth keeping, and a sweep carries on with the
other jobs; the outcomes come back as :class:`JobOutcome` records.

Launchers such as joblib, submitit and Ray run each job in another process (or on another machine), so a
sweep's jobs write their outcomes to ``<sweep folder>/.outcomes/<job number>.json``, which the launching
process reads back once the launcher returns; :class:`SweepRecorder`, a Hydra callback that runs in the
launching process, tells it where the sweep folder is.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import shutil
import sys
import uuid
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from herdctl.config.location import conf_dir
from herdctl.config.mapping import from_mapping
from herdctl.config.schema import RootConfig
from herdctl.errors import ConfigError, HerdctlError

# Composed and validated configs of this process, by conf/ tree, its files' state, config name and
# overrides: Hydra reads and merges some 20 YAML files a compose (about 0.5 s), and a report, a benchmark's
# reruns or the test suite compose the same overrides again (a third of the suite's composes). A hit is a
# deep copy (about 0.03 s), so a caller that changes its config changes only its own; a file of the tree
# edited, added or removed since makes a miss.
_COMPOSED: dict[tuple[Any, ...], DictConfig] = {}
_COMPOSED_MAX = 64


def _tree_state(root: Path) -> tuple[tuple[str, int, int], ...]:
    """Every file under ``root`` with its modification time and size (a few dozen ``stat`` calls)."""
    state = []
    for folder, _, files in os.walk(root):
        for name in files:
            path = os.path.join(folder, name)
            info = os.stat(path)
            state.append((path, info.st_mtime_ns, info.st_size))
    return tuple(sorted(state))


def compose(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """Compose ``conf/<config_name>.yaml`` with Hydra override strings such as ``env.cattle.count=32``.

    The same tree (unchanged), name and overrides compose once per process, and a copy of that result
    after; a bad override raises :class:`ConfigError` every time.
    """
    import copy

    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    root = conf_dir()
    key = (str(root), _tree_state(root), config_name, tuple(overrides))
    if key in _COMPOSED:
        return copy.deepcopy(_COMPOSED[key])
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(root), version_base="1.3", job_name="herdctl"):
            cfg = hydra_compose(config_name=config_name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(hydra_message(exc)) from exc
    root_config(cfg)
    if len(_COMPOSED) >= _COMPOSED_MAX:  # the oldest goes, so that a long plan's memory stays bounded
        del _COMPOSED[next(iter(_COMPOSED))]
    _COMPOSED[key] = copy.deepcopy(cfg)
    return cfg


def root_config(cfg: DictConfig | dict[str, Any]) -> RootConfig:
    """The validated :class:`RootConfig` of a composed config: ``seed=abc`` is a type error, ``seed=-1``
    out of range, whichever command reads the config."""
    from omegaconf.errors import OmegaConfBaseException

    keys = [f.name for f in dataclasses.fields(RootConfig)]
    try:
        data = {key: cfg[key] for key in keys if key in cfg}
    except OmegaConfBaseException as exc:
        raise ConfigError(hydra_message(exc)) from exc
    root = from_mapping(RootConfig, data)
    root.validate()
    return root


def hydra_message(exc: BaseException) -> str:
    """Hydra's message on one line: its first line, the presets of a group it lists ("Available options
    in 'reward'"), its numbered hints, and the cause's detail that names the key."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    lines = str(exc).splitlines()
    for i, line in enumerate(lines):  # a missing preset: name the group's presets, as Hydra's later lines do
        if line.startswith("Available options in "):
            options = []
            for option in lines[i + 1 :]:
                if not option.startswith("\t"):
                    break
                options.append(option.strip())
            text = f"{text}: allowed {', '.join(options)}"
            break
    hints = [line.split(". ", 1)[1] for line in lines[1:] if line[:1].isdigit() and ". " in line]
    if hints:  # Hydra's numbered ways out (an ambiguous comma list): kept, on the one line
        text = f"{text}: {'; '.join(h[:1].lower() + h[1:] for h in hints)}"
    cause = exc.__cause__
    if cause is not None and str(cause).strip():
        detail = str(cause).strip().splitlines()[0]
        if detail not in text:
            text = f"{text} ({detail})"
    return text


# Folders of conf/ that hold no config presets: herdctl benchmark's definitions (herdctl.benchmark.config).
NOT_GROUPS: tuple[str, ...] = ("benchmark",)
# Hydra's own groups a herdctl user picks presets of (conf/config.yaml's defaults; conf/hydra/launcher/).
HYDRA_GROUPS: tuple[str, ...] = ("hydra/launcher",)


@dataclass(frozen=True)
class ConfigGroup:
    """A config group of ``conf/`` and its presets, as Hydra finds them.

    :param name: the group as overrides name it, e.g. ``reward`` or ``env/cattle``.
    :param presets: its presets (the ``.yaml`` names in its folder, and those of installed plugins), sorted.
    :param default: the preset the root config picks; ``None`` where the root config picks none (an optional
        group, added with ``+name=preset``).
    """

    name: str
    presets: tuple[str, ...]
    default: str | None

    @property
    def override(self) -> str:
        """How an override picks a preset: ``reward=`` for a group the root picks, ``+experiment=`` else."""
        return f"{self.name}=" if self.default is not None else f"+{self.name}="


def config_groups(config_name: str = "config") -> list[ConfigGroup]:
    """The config groups of ``conf/`` with their presets and defaults, read through Hydra (so what it lists
    is what an override accepts), ordered by name, Hydra's own groups last."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.object_type import ObjectType
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3", job_name="herdctl"):
            loader = GlobalHydra.instance().config_loader()
            names: list[str] = []
            pending = [g for g in loader.list_groups("") if g not in NOT_GROUPS and g != "hydra"]
            while pending:
                name = pending.pop(0)
                names.append(name)
                pending += [f"{name}/{sub}" for sub in loader.list_groups(name)]
            names = sorted(names) + list(HYDRA_GROUPS)
            choices = hydra_compose(config_name=config_name, return_hydra_config=True).hydra.runtime.choices
            groups = []
            for name in names:
                presets = tuple(sorted(loader.get_group_options(name, results_filter=ObjectType.CONFIG)))
                if presets:
                    groups.append(ConfigGroup(name, presets, choices.get(name)))
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(hydra_message(exc)) from exc
    finally:
        GlobalHydra.instance().clear()
    return groups


def override_completions(incomplete: str, groups: Sequence[ConfigGroup] | None = None) -> list[str]:
    """Shell completions of a partly typed override: the groups (``rew`` -> ``reward=``), then a group's
    presets (``reward=r`` -> ``reward=ring``; ``+experiment=`` -> its presets)."""
    groups = config_groups() if groups is None else groups
    if "=" not in incomplete:
        return [g.override for g in groups if g.override.startswith(incomplete)]
    key, _, value = incomplete.partition("=")
    name = key.lstrip("+~")
    return [f"{key}={p}" for g in groups if g.name == name for p in g.presets if p.startswith(value)]


# Hydra options herdctl passes through; any other dash argument is refused by name.
_FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p"}
_FLAGS = {"-m", "--multirun", "--resolve"}
# Where a sweep's jobs leave their outcomes, inside the sweep folder (hidden: not a run folder).
OUTCOMES_DIR = ".outcomes"
# Sweep folders of the multiruns this process launched, by run_hydra call (see SweepRecorder).
_sweep_dirs: dict[str, str] = {}


@dataclass
class JobOutcome:
    """What one Hydra job did."""

    overrides: list[str]
    output_dir: str
    ok: bool
    error: str | None = None
    value: Any = None


class SweepRecorder(Callback):
    """Hydra callback that notes, in the launching process, the folder a multirun puts its jobs in.

    :param token: the :func:`run_hydra` call it reports to.
    :param jobs: how many jobs the sweep makes (``None``: not known before it runs), for its log line.
    """

    def __init__(self, token: str, jobs: int | None = None) -> None:
        self.token = token
        self.jobs = jobs

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        _sweep_dirs[self.token] = str(config.hydra.sweep.dir)
        count = "" if self.jobs is None else f"{self.jobs} jobs "
        logging.getLogger("herdctl").info("sweep of %sin %s", count, config.hydra.sweep.dir)


@dataclass(frozen=True)
class HydraArgs:
    """herdctl's split of a Hydra command line."""

    overrides: list[str]
    multirun: bool
    print_config: str | None  # --cfg job|hydra|all
    passthrough: list[str]


def split_args(args: Sequence[str]) -> HydraArgs:
    """Separate overrides from the Hydra flags herdctl supports, refusing unknown flags by name."""
    overrides: list[str] = []
    passthrough: list[str] = []
    multirun = False
    print_config = None
    it = iter(args)
    for arg in it:
        if arg in _FLAGS:
            multirun = multirun or arg in ("-m", "--multirun")
            passthrough.append(arg)
        elif arg in _FLAGS_WITH_VALUE:
            value = next(it, None)
            if value is None:
                raise ConfigError(f"{arg} needs a value")
            if arg in ("--cfg", "-c"):
                if value not in ("job", "hydra", "all"):
                    raise ConfigError(f"--cfg {value!r} is unknown: allowed job, hydra, all")
                print_config = value
            passthrough += [arg, value]
        elif arg in ("--config-dir", "-cd"):  # Hydra's own flag adds a search path; herdctl's replaces conf/
            raise ConfigError(f"{arg} goes before the command: herdctl --config-dir DIR train ...")
        elif arg.startswith("-"):
            allowed = ", ".join(sorted(_FLAGS | _FLAGS_WITH_VALUE))
            raise ConfigError(f"unknown option {arg!r}: allowed {allowed}, or key=value overrides")
        else:
            if "=" not in arg:
                raise ConfigError(f"override {arg!r} is not of the form key=value")
            overrides.append(arg)
    return HydraArgs(overrides, multirun, print_config, passthrough)


def sweep_variants(overrides: Sequence[str]) -> list[list[str]]:
    """Override lists that between them use every value of every sweep (``k=a,b``, ``range(...)``) once:
    the first values of all sweeps, then each other value of one sweep with the others at their first."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except Exception as exc:  # Hydra's parser raises its own OverrideParseException with the position
        raise ConfigError(str(exc).splitlines()[0]) from exc
    choices: list[list[str]] = []
    for override, text in zip(parsed, overrides, strict=True):
        if override.is_sweep_override():
            key = override.get_key_element()
            choices.append([f"{key}={value}" for value in override.sweep_string_iterator()])
        else:
            choices.append([text])
    base = [c[0] for c in choices]
    variants = [base]
    for i, c in enumerate(choices):
        for value in c[1:]:
            variants.append(base[:i] + [value] + base[i + 1 :])
    return variants


def sweep_size(overrides: Sequence[str]) -> int | None:
    """How many jobs a multirun of ``overrides`` makes (the product of every sweep's values, as Hydra's
    basic sweeper composes them), or None where a sweep's values are not known in advance (``glob``)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
        jobs = 1
        for override in parsed:
            if override.is_sweep_override():
                jobs *= len(list(override.sweep_string_iterator()))
    except Exception:  # Hydra's parser and a glob's iterator raise their own kinds
        return None
    return jobs


def _note_job_done(sweep_dir: Path, num: int, total: int | None, outcome: JobOutcome) -> None:
    """Write job ``num``'s outcome and log one line: how many of the sweep's jobs are done (the outcomes its
    jobs left, whichever process ran them) and how this one ended. The write and the count hold one lock
    (POSIX ``flock``; none where there is no ``fcntl``), so two jobs that end together count 2 and 3, not
    3 and 3."""
    folder = sweep_dir / OUTCOMES_DIR
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "a") as lock:
        try:
            import fcntl

            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        except ImportError:
            pass
        _write_outcome(sweep_dir, num, outcome)
        done = len(list(folder.glob("*.json")))
    of = "" if total is None else f" of {total}"
    how = "completed" if outcome.ok else f"failed: {outcome.error}"
    logging.getLogger("herdctl").info(
        "sweep: %d%s jobs done; %s %s (%s)", done, of, " ".join(outcome.overrides), how, outcome.output_dir
    )


def prevalidate(overrides: Sequence[str], validate: Callable[[DictConfig], None], multirun: bool) -> None:
    """Compose and validate before Hydra makes a folder (Hydra's own settings are left to Hydra)."""
    own = [o for o in overrides if not o.lstrip("+~").startswith("hydra")]
    for variant in sweep_variants(own) if multirun else [own]:
        validate(compose(variant))


def run_hydra(
    task: Callable[[DictConfig, Path], Any],
    args: Sequence[str],
    validate: Callable[[DictConfig], None],
    config_name: str = "config",
) -> list[JobOutcome]:
    """Run ``task(cfg, output_dir)`` as a Hydra app over the herdctl ``conf/`` tree.

    :param task: the job; it gets the composed config and the job's run folder.
    :param args: overrides and Hydra flags (``-m``, ``--cfg job``, ...), as typed after the command.
    :param validate: raises :class:`ConfigError` for a config the task cannot run.
    :param config_name: the primary config in ``conf/``.

    :return: One outcome per job (none for ``--cfg``, which only prints).
    """
    import hydra
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    parsed = split_args(args)
    if parsed.print_config is None:
        prevalidate(parsed.overrides, validate, parsed.multirun)
    outcomes: list[JobOutcome] = []
    jobs = sweep_size([o for o in parsed.overrides if not o.lstrip("+~").startswith("hydra")])

    def job(cfg: DictConfig) -> None:
        runtime = HydraConfig.get()
        output_dir = Path(runtime.runtime.output_dir)
        overrides = list(runtime.overrides.task)
        hydra_argv, sys.argv = sys.argv, list(saved_argv)  # the task records the command line as typed
        try:
            validate(cfg)
            value = task(cfg, output_dir)
        except KeyboardInterrupt:
            _discard_if_empty(output_dir)  # stopped before the run was made: no folder of Hydra's left
            raise
        except HerdctlError as exc:
            _discard_if_empty(output_dir)
            outcome = JobOutcome(overrides, str(output_dir), False, str(exc))
        except Exception as exc:  # one job's bug must not end a sweep; the traceback goes to the job log
            logging.getLogger("herdctl").exception("job failed")
            outcome = JobOutcome(overrides, str(output_dir), False, f"{type(exc).__name__}: {exc}")
        else:
            outcome = JobOutcome(overrides, str(output_dir), True, value=value)
        finally:
            sys.argv = hydra_argv
        if parsed.multirun:  # the job may run in another process: its outcome goes through a file
            _note_job_done(Path(runtime.sweep.dir), int(runtime.job.num), jobs, outcome)
        else:
            outcomes.append(outcome)

    saved_argv = list(sys.argv)
    entry = hydra.main(config_path=str(conf_dir()), config_name=config_name, version_base="1.3")(job)
    GlobalHydra.instance().clear()
    # Let errors Hydra itself raises reach herdctl's one-line handler instead of Hydra's printed report.
    os.environ.setdefault("HYDRA_FULL_ERROR", "1")
    token = uuid.uuid4().hex
    recorder = [
        f"++hydra.callbacks.herdctl_sweep._target_={SweepRecorder.__module__}.{SweepRecorder.__qualname__}",
        f"++hydra.callbacks.herdctl_sweep.token={token}",
        f"++hydra.callbacks.herdctl_sweep.jobs={'null' if jobs is None else jobs}",
    ]
    own = recorder if parsed.multirun and parsed.print_config is None else []
    sys.argv = [saved_argv[0] if saved_argv else "herdctl", *parsed.overrides, *own, *parsed.passthrough]
    try:
        with warnings.catch_warnings():
            # conf/hydra/launcher/ documents the launcher plugins' own configs under their names, which
            # Hydra merges onto the plugins' schemas, with a deprecation notice herdctl's users need not see.
            warnings.filterwarnings("ignore", message=r"\s*'hydra/launcher/.*validated against ConfigStore")
            entry()
    except (HydraException, OmegaConfBaseException) as exc:
        # Hydra's own errors (``--cfg job`` composes without herdctl's pre-validation): one line, with the
        # presets of a misspelled group, as compose() reports them.
        raise ConfigError(hydra_message(exc)) from exc
    finally:
        sys.argv = saved_argv
        GlobalHydra.instance().clear()
        sweep_dir = _sweep_dirs.pop(token, None)
        if parsed.multirun:
            _release_job_workers()
    if sweep_dir is not None:
        outcomes = _read_outcomes(Path(sweep_dir))
    return outcomes


def _release_job_workers() -> None:
    """Shut down joblib's reusable loky workers after a sweep. They keep the working directory they were
    started in, and Hydra resolves a job's relative sweep folder in the worker: a second sweep from another
    directory in the same process (the Python API, the tests) would put its jobs under the first one's."""
    loky = sys.modules.get("joblib.externals.loky")
    if loky is not None:
        loky.get_reusable_executor().shutdown(wait=True)


def _write_outcome(sweep_dir: Path, num: int, outcome: JobOutcome) -> None:
    """``<sweep_dir>/.outcomes/<num>.json``, written whole or not at all."""
    folder = sweep_dir / OUTCOMES_DIR
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{num}.json"
    tmp = folder / f".{num}.json.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(asdict(outcome), default=str))
    tmp.replace(path)


def _read_outcomes(sweep_dir: Path) -> list[JobOutcome]:
    """The outcomes the sweep's jobs left, in job order; the folder they were in is removed."""
    folder = sweep_dir / OUTCOMES_DIR
    if not folder.is_dir():
        return []
    files = sorted(folder.glob("*.json"), key=lambda p: int(p.stem))
    outcomes = [JobOutcome(**json.loads(p.read_text())) for p in files]
    shutil.rmtree(folder, ignore_errors=True)
    return outcomes


def _discard_if_empty(output_dir: Path) -> None:
    """Remove a job folder that holds nothing but Hydra's own files and empty folders, and no manifest (a
    job that failed or was stopped before its run was made: no half-made run folders)."""
    if not output_dir.is_dir() or (output_dir / "manifest.json").exists():
        return
    own = {".hydra", "herdctl.log"}
    if all(p.name in own or (p.is_dir() and not any(p.iterdir())) for p in output_dir.iterdir()):
        shutil.rmtree(output_dir)


# Hydra's default job logging (hydra/conf/hydra/job_logging/default.yaml), for runs continued without Hydra.
LOG_FORMAT = "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"
LOG_FILE = "herdctl.log"  # hydra.job.name (conf/config.yaml) + .log, in the run folder


@contextlib.contextmanager
def job_logging(run_dir: Path) -> Iterator[None]:
    """Log as a Hydra job does, for the duration: INFO and up to stdout and appended to
    ``<run_dir>/herdctl.log``, in Hydra's format. The root logger's handlers and level are restored after.
    ``herdctl train resume=...`` runs without Hydra, and logs so too."""
    root = logging.getLogger()
    saved = (list(root.handlers), root.level)
    formatter = logging.Formatter(LOG_FORMAT)
    handlers: list[logging.Handler] = [
        logging.StreamHandler(sys.stdout),
        logging.FileHandler(run_dir / LOG_FILE, mode="a", encoding="utf-8"),
    ]
    for handler in handlers:
        handler.setFormatter(formatter)
    root.handlers = handlers
    root.setLevel(logging.INFO)
    try:
        yield
    finally:
        root.handlers, _ = saved
        root.setLevel(saved[1])
        for handler in handlers:
            handler.close()
