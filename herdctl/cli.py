"""The ``herdctl`` command line: parse, compose the config, call one library function, print.

Errors meant for the user are one line on stderr and a non-zero exit; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperCommand
from typer.exceptions import TyperException

from herdctl._version import __version__
from herdctl.errors import HerdctlError
from herdctl.registry.cli import runs_app

app = typer.Typer(
    name="herdctl",
    help="Experiment manager for multi-drone cattle herding with reinforcement learning.",
    no_args_is_help=True,
    # Help in click's plain layout: rich markup would read the "[default: ...]" of option help as a tag and
    # drop it, and plain text pipes and wraps well.
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"herdctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version_callback, is_eager=True, help="Show the version.")
    ] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
    config_dir: Annotated[
        Path | None,
        typer.Option(
            "--config-dir",
            help="Read this conf/ tree instead of herdctl's (start from a copy of `herdctl config --where`); "
            "wins over $HERDCTL_CONF_DIR. Give it before the command.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Train, evaluate and report drone herding policies; see the README for the two-command start."""
    if config_dir is not None:
        from herdctl.config.location import use_conf_dir

        use_conf_dir(config_dir)


class OverridesCommand(TyperCommand):
    """A command that takes Hydra overrides: its ``--help`` ends with the config groups of ``conf/`` and
    their presets, read from conf/ when the help is shown."""

    def format_epilog(self, ctx: Any, formatter: Any) -> None:  # click's Context and HelpFormatter
        super().format_epilog(ctx, formatter)
        from herdctl.config.hydra import config_groups

        try:
            groups = config_groups()
        except HerdctlError as exc:
            formatter.write_paragraph()
            formatter.write_text(f"Config groups: not available ({exc})")
            return
        with formatter.section("Config groups (pick a preset with group=preset; * the default)"):
            formatter.write_dl(
                [(g.override, ", ".join(p + "*" * (p == g.default) for p in g.presets)) for g in groups]
            )


def _complete_override(incomplete: str) -> list[str]:
    from herdctl.config.hydra import override_completions

    try:
        return override_completions(incomplete)
    except HerdctlError:
        return []


OverridesArg = Annotated[
    list[str] | None,
    typer.Argument(
        help="Hydra overrides, e.g. env.cattle.count=32 drones.max=8", autocompletion=_complete_override
    ),
]


@app.command("config", cls=OverridesCommand)
def config_command(
    overrides: OverridesArg = None,
    where: Annotated[
        bool,
        typer.Option(
            "--where",
            help="Print the conf/ folder in use (--config-dir, else $HERDCTL_CONF_DIR, else herdctl's own) "
            "and exit.",
        ),
    ] = False,
) -> None:
    """Compose and validate the config from conf/ with overrides, and print it as YAML."""
    if where:  # before the imports below, which bring in torch
        from herdctl.config.location import conf_dir

        typer.echo(conf_dir())
        return
    from omegaconf import OmegaConf

    from herdctl.config.hydra import compose
    from herdctl.config.schema import world_config
    from herdctl.train.plan import plan_training

    cfg = compose(overrides or [])
    world_config(cfg)
    plan_training(cfg)
    typer.echo(OmegaConf.to_yaml(cfg), nl=False)


# train and eval take Hydra's flags (-m, --cfg job) among the overrides, passed through as they are.
HydraArgs = Annotated[
    list[str] | None,
    typer.Argument(
        help="Hydra overrides (key=value, group=preset) and Hydra's flags -m, --cfg job",
        autocompletion=_complete_override,
        show_default=False,
    ),
]


EvalArgs = Annotated[
    list[str] | None,
    typer.Argument(
        help="run=RUN or controller=NAME, and Hydra overrides (key=value, group=preset)",
        autocompletion=_complete_override,
        show_default=False,
    ),
]


@app.command("train", cls=OverridesCommand, context_settings={"ignore_unknown_options": True})
def train_command(args: HydraArgs = None) -> None:
    """Train over the curriculum: herdctl train key=value... -m --cfg job, or resume=RUN_FOLDER.

    Overrides go to Hydra (e.g. +experiment=smoke seed=3 drones.max=8); -m sweeps comma lists, one run
    folder per job under runs/. resume=<run folder> continues an interrupted or killed run.
    """
    from herdctl.train.launch import train_from_args

    for outcome in train_from_args(list(args or [])):
        summary = outcome.value or {}
        typer.echo(
            f"run {outcome.output_dir}: level {summary.get('level')} reached, "
            f"{summary.get('agent_steps', 0):,} agent-steps at {summary.get('agent_steps_per_s', 0):,.0f}/s"
        )


env_app = typer.Typer(help="The herding environment: observation layout and spaces.", no_args_is_help=True)
app.add_typer(env_app, name="env")
app.add_typer(runs_app, name="runs")


@env_app.command("describe", cls=OverridesCommand)
def env_describe_command(overrides: OverridesArg = None) -> None:
    """Print the observation (paper eq. 8) and global-state layouts of the composed config as tables."""
    from herdctl.config.hydra import compose
    from herdctl.env import describe, env_config
    from herdctl.progress import table_console

    console = table_console()
    for renderable in describe(env_config(compose(overrides or []))):
        console.print(renderable)


@env_app.command("warmup")
def env_warmup_command() -> None:
    """Compile herdctl's numba loops into numba's on-disk cache, so that a first run does not wait for them
    (make setup runs it)."""
    from herdctl.env.warmup import compile_loops

    typer.echo(f"herdctl: compiled loops ready in {compile_loops():.1f} s")


@app.command("eval", cls=OverridesCommand, context_settings={"ignore_unknown_options": True})
def eval_command(
    args: EvalArgs = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing out= folder.")] = False,
) -> None:
    """Evaluate a controller with the paper's protocol: run=RUN controller=rl|cbf|random|rush|strombom.

    Every controller and drone count plays the same seeded episodes; results go to an evaluation folder
    (episodes.csv, summary.json, logs/eval.mcap) inside the run, or runs/ for a baseline. A trained run is
    evaluated under its own shield unless shield= says otherwise.
    """
    from herdctl.evaluate.command import evaluate

    folder = evaluate(list(args or []), force=force)
    typer.echo(f"evaluation written to {folder}")


@app.command("benchmark")
def benchmark_command(
    name: Annotated[
        str | None, typer.Argument(help="A benchmark of conf/benchmark/, e.g. paper_table")
    ] = None,
    results_only: Annotated[
        bool, typer.Option("--results-only", help="Rewrite results/<name>/ from finished evaluations only.")
    ] = False,
    publish: Annotated[
        bool,
        typer.Option(
            "--publish",
            help="Copy the stored results/<name>/headline.md into README.md's section; runs and rewrites "
            "nothing (with --results-only: after rewriting the results).",
        ),
    ] = False,
    root: Annotated[str, typer.Option(help="Where the benchmark's run folders go.")] = "runs/benchmarks",
    results: Annotated[str, typer.Option(help="Where its results go (tracked by git).")] = "results",
) -> None:
    """Train every setup and seed, evaluate every controller under every condition, store the results.

    Steps already done are skipped and interrupted training runs resumed, so running it again finishes it.
    Without a name, list the benchmarks.
    """
    from herdctl.benchmark import config as bconfig
    from herdctl.benchmark import results as bresults
    from herdctl.benchmark.plan import plan_benchmark
    from herdctl.benchmark.runner import run_benchmark
    from herdctl.config.location import conf_dir
    from herdctl.tracking.formats import EPISODES_CSV

    if name is None:
        for known in bconfig.available(conf_dir()):
            typer.echo(known)
        return
    definition = bconfig.load_benchmark(name)
    if results_only:
        plan = plan_benchmark(definition, Path(root))
        missing = [job.folder for job in plan.evals if not (job.folder / EPISODES_CSV).is_file()]
        if missing:
            from herdctl.errors import HerdctlError

            raise HerdctlError(
                f"{len(missing)} evaluations are missing, e.g. {missing[0]}: run without --results-only"
            )
        out = bresults.write_results(
            plan, Path(results) / name, ["herdctl", "benchmark", name, "--results-only"]
        )
        typer.echo(f"results written to {out}")
    elif not publish:  # publishing alone copies what is stored: a rewrite would stamp today's tree on it
        run_benchmark(definition, Path(root), Path(results), say=typer.echo)
    if publish:
        changed = bresults.publish(name, results=Path(results))
        typer.echo("README.md updated" if changed else "README.md already shows these results")


def _register_report_commands() -> None:
    from herdctl.report.cli import render_command, report_command

    app.command("report")(report_command)
    app.command("render")(render_command)


_register_report_commands()


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit code.

    First thing, SIGINT (also where a shell started herdctl with it ignored, in the background) and SIGTERM
    are made to end the command as Ctrl-C does (:mod:`herdctl.tracking.signals`), so that a run stopped
    during its set-up is marked interrupted too; the previous handlers are back once it returns.
    """
    from herdctl.tracking.signals import stop_signals

    with stop_signals():
        return _run(argv)


def _run(argv: list[str] | None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    try:
        code = app(args=args, prog_name="herdctl", standalone_mode=False)
        # Typer turns Ctrl-C (and herdctl's SIGTERM) into Exit(130) and, outside standalone mode, returns
        # that code instead of raising it.
        if isinstance(code, int) and code != 0:
            if code == 130:
                typer.echo("aborted", err=True)
            return code
    except typer.Exit as exc:
        return exc.exit_code
    except TyperException as exc:  # usage errors: unknown option, missing argument
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        else:
            typer.echo(f"error: {exc.format_message()}", err=True)
        return exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("aborted", err=True)
        return 130
    except HerdctlError as exc:
        if debug:
            raise
        typer.echo(f"error: {exc}", err=True)
        return 2
    except Exception as exc:  # anything unexpected: still one line, the traceback behind --debug
        if debug:
            raise
        typer.echo(f"error: {type(exc).__name__}: {exc} (run with --debug for the traceback)", err=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
