"""``stylevla`` command line: one verb per stage, each a thin wrapper over the library."""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
from pathlib import Path
from typing import NoReturn

import click
from rich.console import Console

from stylevla.constants import DEFAULT_API_KEY_ENV, OBSTACLE_PREDICTIONS

#: Tables (Table II, separability) need ~110 columns; pipes and `make` report 80.
console = Console(width=max(shutil.get_terminal_size((120, 24)).columns, 110))
err = Console(stderr=True)


class _CliError(click.ClickException):
    """An error the user can fix: shown as one plain line ``error: ...`` on stderr, exit 2."""

    exit_code = 2

    def show(self, file=None) -> None:
        click.echo(f"error: {' '.join(self.format_message().split())}", err=True)


def _fail(message: object) -> NoReturn:
    """Stop the command with ``error: MESSAGE`` (one line) and exit code 2."""
    raise _CliError(str(message))


def _param_name(param: click.Parameter | None) -> str:
    if isinstance(param, click.Option):
        return param.opts[-1]
    return param.human_readable_name if param is not None else "path"


class _Folder(click.ParamType):
    """A folder of one kind (``stylevla.folders``): one a command reads (checked to be that
    kind) or, with ``output``, one it writes (refused when it is a file or another kind)."""

    name = "folder"

    def __init__(self, kind: str | None, output: bool = False) -> None:
        self.kind = kind
        self.output = output

    def convert(self, value, param, ctx) -> Path:
        from stylevla import folders

        try:
            if self.output:
                return folders.check_output(value, self.kind)
            return folders.require(value, self.kind)
        except folders.FolderError as exc:
            raise _CliError(f"{_param_name(param)}: {exc}") from None


class _File(click.ParamType):
    """An existing file (a config, a template), or with ``output`` a file to write: a folder
    there (or a missing input) is a one-line error."""

    name = "file"

    def __init__(self, output: bool = False) -> None:
        self.output = output

    def convert(self, value, param, ctx) -> Path:
        path = Path(value)
        if path.is_dir():
            raise _CliError(f"{_param_name(param)}: {path} is a folder, not a file")
        if self.output:
            parent = path.parent
            while not parent.exists() and parent != parent.parent:
                parent = parent.parent
            if parent.exists() and not parent.is_dir():
                raise _CliError(
                    f"{_param_name(param)}: {parent} is a file, so {path} cannot be created"
                )
        elif not path.is_file():
            raise _CliError(f"{_param_name(param)}: {path} does not exist")
        return path


class _ModelOption(click.Option):
    """``--model``: its help lists every form the runner registry knows, filled in when help
    is shown (so the baselines module is imported only then)."""

    def get_help_record(self, ctx):
        from stylevla.eval.runners import RUNNER_USAGE

        self.help = f"{self.help or ''} {'; '.join(RUNNER_USAGE.values())}.".strip()
        return super().get_help_record(ctx)


def _config_option(help_text: str):
    """The ``--config`` option of the training commands (an existing YAML file)."""
    return click.option("--config", "config_path", required=True, type=_File(), help=help_text)


def _progress(title: str, fields: str):
    """The progress bar every long command shows: count, rate fields, elapsed time and ETA."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn(f"[bold]{title}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(fields),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
    )


@contextlib.contextmanager
def _route_progress():
    """A progress bar for ``export --route``'s reloading of the source files; yields the
    ``on_route_progress(i, n)`` callback."""
    with _progress("route", "scenarios") as bar:
        task = bar.add_task("route", total=None)

        def update(i: int, n: int) -> None:
            bar.update(task, completed=i, total=n)

        yield update


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="stylevla")
def main() -> None:
    """StyleVLA: style-aware driving trajectories from CommonRoad scenarios to VLM benchmarks."""


def _build_limits() -> tuple[float, float]:
    """``build``'s default time limit per scenario [s] and memory cap per worker [GiB]."""
    from stylevla.dataset.build import DEFAULT_MEMORY_CAP_GIB, DEFAULT_TIME_LIMIT_S

    return DEFAULT_TIME_LIMIT_S, DEFAULT_MEMORY_CAP_GIB


@main.command()
@click.argument("scenarios", nargs=-1, required=True)
@click.option(
    "--out",
    "out",
    required=True,
    type=_Folder("dataset", output=True),
    help="DATA_DIR to write (resumed if it exists).",
)
@click.option(
    "--styles",
    default="default,balanced,comfort,sporty,safety",
    show_default=True,
    help="Comma-separated styles.",
)
@click.option(
    "--horizon",
    type=click.Choice(["3", "5"]),
    default="3",
    show_default=True,
    help="Future horizon in seconds (standard 3, extended 5).",
)
@click.option(
    "--samples",
    type=click.IntRange(16, 20000),
    default=400,
    show_default=True,
    help="Candidate trajectories per planning step (about).",
)
@click.option(
    "--velocities",
    type=click.IntRange(2, 1000),
    default=None,
    help="Target velocities per end time; the lateral offsets take the rest of --samples "
    "(default: a square grid, sqrt(samples / 4) of each).",
)
@click.option(
    "--end-times",
    type=click.IntRange(2, 100),
    default=None,
    help="End times sampled over the horizon (default 4); --samples is shared among them.",
)
@click.option(
    "--workers",
    type=click.IntRange(0, 512),
    default=None,
    help="Worker processes (default: CPU count; 0 runs in this process, without the limits).",
)
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option(
    "--ray-address",
    default=None,
    help="Address of a running Ray cluster (default: start a local one).",
)
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help="Seed for synthetic scenarios and the MCD fits.",
)
@click.option("--limit", type=click.IntRange(1), default=None, help="Process at most N scenarios.")
@click.option(
    "--no-occlusion",
    is_flag=True,
    help="Skip the occlusion-aware cost terms (phantom risk, visibility).",
)
@click.option(
    "--prediction",
    type=click.Choice(OBSTACLE_PREDICTIONS),
    default="log",
    show_default=True,
    help="What the planner checks its candidates against: the other road users' recorded "
    "futures (log) or their present moved on at constant speed and heading, which is all the "
    "prompt tells a model (constant-velocity); executed ticks are always checked against the "
    "log (docs/dataset.md).",
)
@click.option(
    "--prediction-headway",
    type=click.FloatRange(0),
    default=1.0,
    show_default=True,
    help="With --prediction constant-velocity: the headway in seconds that each moving road "
    "user's predicted box reaches back by the horizon's end (0: the bare prediction, which "
    "tailgates).",
)
@click.option(
    "--recovery",
    type=click.IntRange(0),
    default=0,
    show_default=True,
    help="K recovery rollouts per planning problem and style (DART): the state reached after "
    "each 0.5 s tick is perturbed (lateral offset, heading, speed; seeded) and the planner "
    "labels the way back; their instances are flagged recovery (docs/dataset.md).",
)
@click.option(
    "--recovery-driver",
    "recovery_drivers",
    multiple=True,
    metavar="MODEL",
    help="Let MODEL (compact:RUN_DIR, hf:, openai:, baseline:...) drive the recovery rollouts "
    "instead of the noise, the planner labelling every state it reaches and taking over a tick "
    "the model would crash or leave the road in (DAgger; docs/dataset.md). Repeatable: "
    "rollout k is driven by the k-th (cycling), e.g. every DAgger iteration's model so far; "
    "'noise' gives that rollout DART's noise instead (DAgger on top of DART's rollouts).",
)
@click.option(
    "--recovery-view",
    type=click.Choice(["bev", "fpv"]),
    default="bev",
    show_default=True,
    help="The view the recovery driver is shown.",
)
@click.option(
    "--time-limit",
    type=click.FloatRange(0, min_open=True),
    default=_build_limits()[0],
    show_default=True,
    help="Wall-clock limit per scenario file in seconds; a scenario past it is killed and "
    "recorded in failures.jsonl.",
)
@click.option(
    "--memory-cap",
    type=click.FloatRange(0, min_open=True),
    default=_build_limits()[1],
    show_default=True,
    help="Resident memory cap per worker process in GiB; a worker above it is killed and its "
    "scenario recorded in failures.jsonl.",
)
def build(
    scenarios,
    out,
    styles,
    horizon,
    samples,
    velocities,
    end_times,
    workers,
    executor,
    ray_address,
    seed,
    limit,
    no_occlusion,
    prediction,
    prediction_headway,
    recovery,
    recovery_drivers,
    recovery_view,
    time_limit,
    memory_cap,
) -> None:
    """Plan every style closed-loop on SCENARIOS and write planning instances to --out.

    SCENARIOS: CommonRoad XML files, folders (searched recursively), synthetic:N[:SEED] for N
    procedural scenarios, or 'bundled' for the real scenarios shipped with StyleVLA. Files with
    the same content or scenario id as an earlier one are planned once. SIGTERM or SIGINT stops
    the build cleanly; rerunning the same command resumes it.
    """
    from rich.markup import escape

    from stylevla.dataset.build import BuildConfig, BuildError, BuildStopped, build_dataset
    from stylevla.dataset.store import FolderInUse
    from stylevla.styles import parse_styles

    def say(target, text: str) -> None:
        # file names and reasons are printed as they are: no markup, no :emoji: codes
        target.print(text, emoji=False, highlight=False, soft_wrap=True)

    try:
        style_tuple = parse_styles(styles)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--styles") from exc
    try:
        config = BuildConfig(
            styles=style_tuple,
            horizon_s=float(horizon),
            samples=samples,
            velocities=velocities,
            end_times=end_times,
            seed=seed,
            occlusion=not no_occlusion,
            prediction=prediction,
            prediction_headway_s=prediction_headway,
            recovery=recovery,
            recovery_drivers=tuple(recovery_drivers),
            recovery_view=recovery_view,
        )
    except ValueError as exc:
        raise click.UsageError(str(exc)) from exc
    drivers = None
    if config.model_drivers():  # the model-driven rollouts (DAgger) of the drive layer
        from stylevla.drive.dagger import MODEL_DRIVERS as drivers
    workers = (os.cpu_count() or 1) if workers is None else workers
    counts = {"instances": 0}
    bars: dict = {}

    def on_generated(i, n):
        if "synthetic" not in bars:
            gen = _progress("synthetic", "scenario files written")
            gen.start()
            bars["synthetic"] = (gen, gen.add_task("synthetic", total=n))
        gen, task = bars["synthetic"]
        gen.update(task, completed=i, total=n)
        if i == n:
            gen.stop()
            del bars["synthetic"]

    def on_progress(outcome, i, n):
        if "build" not in bars:
            progress = _progress(
                "build",
                "scenarios · {task.fields[instances]} instances · {task.fields[rate]:.1f} inst/s",
            )
            progress.start()
            bars["build"] = (progress, progress.add_task("build", total=n, instances=0, rate=0.0))
        progress, bar = bars["build"]
        if outcome is None:
            return
        counts["instances"] += outcome.n_instances
        elapsed = progress.tasks[0].elapsed or 1e-9
        progress.update(
            bar,
            completed=i,
            total=n,
            instances=counts["instances"],
            rate=counts["instances"] / elapsed,
        )
        if outcome.status != "done":
            say(
                progress.console,
                f"[yellow]skipped[/] {escape(outcome.file)}: {escape(outcome.reason)}",
            )
        for pp_id, reason in outcome.problem_failures:
            say(
                progress.console,
                f"[yellow]skipped[/] {escape(outcome.file)} planning problem {pp_id}: "
                f"{escape(reason)}",
            )

    try:
        summary = build_dataset(
            list(scenarios),
            out,
            config,
            workers=workers,
            executor=executor,
            ray_address=ray_address,
            limit=limit,
            on_progress=on_progress,
            time_limit_s=time_limit,
            memory_cap_gib=memory_cap,
            on_generated=on_generated,
            drivers=drivers,
        )
    except BuildError as exc:
        _fail(exc)
    except FolderInUse as exc:
        say(err, f"[red]error:[/] {escape(str(exc))}")
        sys.exit(1)
    except BuildStopped as exc:
        say(err, f"[yellow]{escape(str(exc))}[/]")
        sys.exit(128 + exc.signum)
    finally:
        for progress, _ in bars.values():
            progress.stop()
    rate = summary.instances / summary.seconds if summary.seconds > 0 else 0.0
    if summary.rebuilt is not None:
        old, removed = summary.rebuilt
        say(
            console,
            f"[yellow]rebuilt[/]: {escape(str(out))} was written by build version {old}; "
            f"its {removed} shards were replanned from scratch",
        )
    say(
        console,
        f"[bold]done[/]: {summary.done} scenarios planned, {summary.skipped_existing} already complete, "
        f"{len(summary.failed)} skipped · {summary.instances} new instances in {summary.seconds:.1f} s ({rate:.1f}/s)",
    )
    for file, reason in summary.failed:
        say(console, f"  [yellow]skipped[/] {escape(file)}: {escape(reason)}")
    if summary.instances_per_style:
        console.print(
            "  instances per style: "
            + ", ".join(f"{s} {summary.instances_per_style[s]}" for s in style_tuple)
        )
    if summary.recovery_instances:
        console.print(f"  of them from recovery rollouts: {summary.recovery_instances}")
    for style, info in summary.filter_summary.items():
        console.print(f"  {style}: kept {info['kept']}/{info['n']} ({info['kept_pct']:.1f} %)")
    failures = out / "failures.jsonl"  # written only where a file failed, now or before
    failed_at = escape(str(failures)) if failures.exists() else "none"
    say(console, f"failures: {failed_at} · stats: stylevla stats {escape(str(out))}")
    real_failures = [r for _, r in summary.failed if not r.startswith("duplicate:")]
    if summary.done == 0 and summary.skipped_existing == 0 and real_failures:
        say(
            err, "[red]error:[/] no scenario could be planned (reasons above and in failures.jsonl)"
        )
        sys.exit(1)


@main.command()
@click.argument("data_dir", type=_Folder("dataset"))
def stats(data_dir: Path) -> None:
    """The paper's Table II for DATA_DIR (kept vs. all, per style) and style separability."""
    from stylevla.dataset.stats import print_stats

    print_stats(data_dir, console)


@main.command("filter")
@click.argument("data_dir", type=_Folder("dataset"))
@click.option(
    "--threshold",
    type=click.FloatRange(0, 100),
    default=None,
    help="New conformance threshold (default: keep the saved one).",
)
@click.option(
    "--refit", is_flag=True, help="Fit the MCD Gaussians again instead of reusing filter.json."
)
@click.option("--seed", type=int, default=0, show_default=True)
def filter_cmd(data_dir: Path, threshold, refit, seed) -> None:
    """Re-apply the conformance filter without planning again."""
    from stylevla.dataset.conformance import apply_filter, refilter
    from stylevla.dataset.instance import CONFORMANCE_THRESHOLD

    if refit:
        result = apply_filter(
            data_dir, threshold=CONFORMANCE_THRESHOLD if threshold is None else threshold, seed=seed
        )
    else:
        try:
            result = refilter(data_dir, threshold)
        except FileNotFoundError as exc:
            _fail(exc)
    for style, info in result.items():
        console.print(f"{style}: kept {info['kept']}/{info['n']} ({info['kept_pct']:.1f} %)")


@main.command()
@click.argument("data_dir", type=_Folder("dataset"))
@click.option(
    "--views", default="bev,fpv", show_default=True, help="Comma-separated views: bev, fpv."
)
@click.option(
    "--backend",
    type=click.Choice(["native", "mprenderer", "carla"]),
    default="native",
    show_default=True,
    help="native for both views; mprenderer (BEV reference) or carla (FPV, needs a running CARLA server).",
)
@click.option(
    "--workers",
    type=click.IntRange(0, 512),
    default=None,
    help="Worker processes (default: CPU count; 0 runs in this process).",
)
@click.option("--carla-host", default="127.0.0.1", show_default=True)
@click.option("--carla-port", type=int, default=2000, show_default=True)
@click.option(
    "--kept-only",
    is_flag=True,
    help="Draw only the conformance-kept instances (what the default export uses); "
    "a later run without it draws the rest.",
)
def render(data_dir: Path, views, backend, workers, carla_host, carla_port, kept_only) -> None:
    """Render every planning instance of DATA_DIR (BEV and/or first-person view)."""
    from stylevla.render.run import RenderConfig, parse_views, render_dataset

    try:
        view_tuple = parse_views(views)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--views") from exc
    config = RenderConfig(
        views=view_tuple,
        backend=backend,
        carla_host=carla_host,
        carla_port=carla_port,
        kept_only=kept_only,
    )
    workers = (os.cpu_count() or 1) if workers is None else workers
    with _progress("render", "scenarios") as progress:
        bar = progress.add_task("render", total=None)

        def on_progress(outcome, i, n):
            progress.update(bar, completed=i, total=n)
            if outcome.error:
                progress.console.print(f"[yellow]failed[/] {outcome.key}: {outcome.error}")

        try:
            summary = render_dataset(data_dir, config, workers=workers, on_progress=on_progress)
        except Exception as exc:  # e.g. no CARLA server: a clear one-line message
            if type(exc).__name__ in {"CarlaUnavailable", "ValueError"}:
                _fail(exc)
            if type(exc).__name__ == "FolderInUse":
                from rich.markup import escape

                err.print(
                    f"[red]error:[/] {escape(str(exc))}",
                    emoji=False,
                    highlight=False,
                    soft_wrap=True,
                )
                sys.exit(1)
            raise
    for view in view_tuple:
        rejected = {r: n for (v, r), n in summary.rejected.items() if v == view}
        console.print(
            f"{view}: {summary.rendered[view]} rendered, {summary.existing[view]} already there, "
            f"{sum(rejected.values())} rejected"
            + (
                f" ({', '.join(f'{r} {n}' for r, n in sorted(rejected.items()))})"
                if rejected
                else ""
            )
            + (f", {summary.not_kept[view]} not kept (left undrawn)" if kept_only else "")
        )
    for key, error in summary.errors:
        console.print(f"  [yellow]failed[/] {key}: {error}")
    console.print(
        f"{summary.seconds:.1f} s · quality summary: {data_dir / 'renders' / 'quality.json'}"
    )
    frames = sum(summary.rendered.values()) + sum(summary.existing.values())
    if summary.errors and not frames:  # every shard failed: nothing was drawn
        _fail(f"no frame drawn: all {len(summary.errors)} shards failed (reasons above)")


@main.command()
@click.argument("data_dir", type=_Folder("dataset"))
@click.option(
    "--scenario",
    "scenario_id",
    required=True,
    help="Scenario id (as in the instances' scenario_id).",
)
def review(data_dir: Path, scenario_id: str) -> None:
    """Write a contact sheet of a scenario's frames; rejects listed in review/rejects.txt are honoured by export."""
    from stylevla.render.review import write_contact_sheet

    try:
        path = write_contact_sheet(data_dir, scenario_id)
    except (KeyError, ValueError, FileNotFoundError) as exc:
        _fail(exc)
    console.print(f"contact sheet: {path}")
    console.print(
        f"reject list (one instance or scenario id per line): {data_dir / 'review' / 'rejects.txt'}"
    )


@main.command()
@click.argument("data_dir", type=_Folder("dataset"))
@click.option(
    "--out",
    "out",
    required=True,
    type=_Folder("export", output=True),
    help="EXPORT_DIR to write.",
)
@click.option("--view", type=click.Choice(["bev", "fpv"]), default="bev", show_default=True)
@click.option("--horizon", type=click.Choice(["3", "5"]), default="3", show_default=True)
@click.option(
    "--ratios",
    default="0.8,0.1,0.1",
    show_default=True,
    help="train,val,test shares of the instances, whole maps (or scenarios, see --split-by) at a time.",
)
@click.option(
    "--split-by",
    type=click.Choice(["map", "scenario"]),
    default="map",
    show_default=True,
    help="Keep every scenario of a map (COUNTRY_CITY-N: they share their roads) in one split, "
    "or only each scenario.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--all",
    "include_all",
    is_flag=True,
    help="Export every instance, not only those that pass the conformance filter.",
)
@click.option(
    "--template",
    "template_path",
    type=_File(),
    default=None,
    help="Prompt template JSON (e.g. from `stylevla prompt optimize`).",
)
@click.option(
    "--held-out-commands",
    is_flag=True,
    help="Give val and test samples style-command paraphrases that training never uses "
    "(same splits and samples as without it: for measuring generalisation to new wording).",
)
@click.option(
    "--ambiguous",
    type=click.Choice(["drop-train", "keep", "drop-all"]),
    default="drop-train",
    show_default=True,
    help="Drop ambiguous samples (every style's future from the state within --ambiguity-tol "
    "of the requested style's: the command changes nothing) from train, from no split, or "
    "from every split.",
)
@click.option(
    "--counterfactual/--no-counterfactual",
    default=True,
    show_default=True,
    help="Add counterfactual train samples: each kept train state again with every other "
    "style's command whose future differs by --ambiguity-tol or more, that style's future as "
    "the answer (meta.counterfactual = true).",
)
@click.option(
    "--recovery/--no-recovery",
    default=True,
    show_default=True,
    help="Export the dataset's recovery instances (build --recovery K) as train samples "
    "(meta.recovery = true; those of val/test maps are left out).",
)
@click.option(
    "--recovery-filter",
    type=click.Choice(["kept", "all"]),
    default="kept",
    show_default=True,
    help="Recovery samples only where the conformance filter kept them (as every other "
    "sample), or all of them.",
)
@click.option(
    "--ambiguity-tol",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    help="ADE in metres below which two styles' futures count as the same (default 0.3).",
)
@click.option(
    "--route",
    is_flag=True,
    help="Add a Route Ahead section to every prompt (beyond the paper): the planner's target "
    "speed and where its route goes 10, 20 and 40 m ahead, computed from the files the "
    "dataset was built from (instances whose file is gone or changed are left out, counted).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Processes that load the source files again for --route.",
)
@click.option(
    "--hf/--no-hf",
    default=True,
    show_default=True,
    help="Write the HF datasets Parquet files (hf/). They embed every frame's bytes again "
    "(images/ are hard links to the renders where the file system allows); nothing in "
    "StyleVLA reads them, peer trainers read llamafactory/.",
)
def export(
    data_dir: Path,
    out: Path,
    view,
    horizon,
    ratios,
    seed,
    include_all,
    template_path,
    held_out_commands,
    split_by,
    ambiguous,
    counterfactual,
    recovery,
    recovery_filter,
    ambiguity_tol,
    route,
    workers,
    hf,
) -> None:
    """Export instruction data (LLaVA JSON, HF datasets Parquet, LLaMA-Factory/ms-swift layout)."""
    from stylevla.dataset.ambiguity import AMBIGUITY_ADE_M
    from stylevla.export.llava import export_dataset
    from stylevla.export.prompts import DEFAULT_TEMPLATE, load_template, with_route_section
    from stylevla.export.splits import SPLITS
    from stylevla.render.review import load_rejects

    try:
        parts = tuple(float(x) for x in ratios.split(","))
        if len(parts) != 3 or any(p < 0 for p in parts) or abs(sum(parts) - 1.0) > 1e-6:
            raise ValueError
    except ValueError:
        raise click.BadParameter(
            "expected three non-negative shares summing to 1, e.g. 0.8,0.1,0.1",
            param_hint="--ratios",
        ) from None
    template = load_template(template_path) if template_path else DEFAULT_TEMPLATE
    if route:
        template = with_route_section(template)
    progress = _route_progress() if route else contextlib.nullcontext(None)
    try:
        with progress as on_route_progress:
            summary = export_dataset(
                data_dir,
                out,
                view=view,
                horizon=float(horizon),
                ratios=parts,
                seed=seed,
                include_all=include_all,
                rejects=load_rejects(data_dir),
                template=template,
                held_out_eval=held_out_commands,
                split_by=split_by,
                drop_ambiguous={"drop-train": ("train",), "keep": (), "drop-all": SPLITS}[
                    ambiguous
                ],
                counterfactual=counterfactual,
                recovery=recovery,
                recovery_unfiltered=recovery_filter == "all",
                ambiguity_tol=AMBIGUITY_ADE_M if ambiguity_tol is None else ambiguity_tol,
                route_workers=workers,
                on_route_progress=on_route_progress,
                hf=hf,
            )
    except ValueError as exc:
        _fail(exc)
    from rich.table import Table

    from stylevla.styles import STYLES

    c = summary["counts"]
    console.print(
        f"exported {c['exported']} of {c['instances']} instances ({c['not_kept']} not kept by the filter, "
        f"{c['rejected']} rejected in review, {c['no_image']} without a {view} frame) to {out}"
    )
    if summary["settings"].get("route"):
        failed = summary.get("route_failures") or {}
        console.print(
            f"route section: {c['no_route']} instances left out, their scenario's file no longer "
            f"loads ({len(failed)} scenarios; reasons in export_meta.json: route_failures)"
            if c["no_route"]
            else "route section: every exported instance has its route"
        )
    amb = c["ambiguous"]
    console.print(
        f"ambiguous samples dropped: {amb['train']} train, {amb['val']} val, {amb['test']} test; "
        f"counterfactual train samples added: {c['counterfactual']['train']}; "
        f"recovery train samples: {c['recovery']['train']} "
        f"({c['recovery']['not_train']} of val/test maps left out)"
    )
    table = Table(title=f"{view.upper()} export: samples per split and style")
    for col in ("split", "samples", "scenarios", "maps", *STYLES):
        table.add_column(col, justify="right")
    for split in ("train", "val", "test"):
        rep = summary["split_report"][split]
        table.add_row(
            split,
            str(rep["samples"]),
            str(rep["scenarios"]),
            str(rep["maps"]),
            *(
                f"{rep['styles'][s]['count']} ({100 * rep['styles'][s]['share']:.0f}%)"
                for s in STYLES
            ),
        )
    console.print(table)
    console.print(f"details: {out / 'export_meta.json'}")


@main.command("eval")
@click.argument("export_dir", type=_Folder("export"))
@click.option(
    "--split", type=click.Choice(["train", "val", "test"]), default="test", show_default=True
)
@click.option("--model", cls=_ModelOption, required=True, help="One of")
@click.option(
    "--out",
    "out",
    required=True,
    type=_Folder("evaluation run", output=True),
    help="RUN_DIR (resumed if it exists).",
)
@click.option("--limit", type=click.IntRange(1), default=None, help="Evaluate the first N samples.")
@click.option(
    "--concurrency",
    type=click.IntRange(1, 256),
    default=1,
    show_default=True,
    help="Parallel requests.",
)
@click.option("--base-url", default=None, help="OpenAI-compatible endpoint (openai: models).")
@click.option(
    "--api-key-env",
    default=DEFAULT_API_KEY_ENV,
    show_default=True,
    help="Environment variable with the API key (never written anywhere).",
)
@click.option("--temperature", type=float, default=None)
@click.option("--max-tokens", type=click.IntRange(1), default=None)
@click.option("--timeout", type=float, default=None, help="Seconds per request (openai:).")
@click.option("--max-retries", type=click.IntRange(0), default=None)
@click.option("--rate-limit", type=float, default=None, help="Requests per second (openai:).")
@click.option("--device", default=None, help="torch device for hf: models.")
@click.option("--dtype", default=None, help="torch dtype for hf: models, e.g. bfloat16.")
@click.option(
    "--counterfactual",
    type=click.Choice(["none", "distinct", "all"]),
    default="distinct",
    show_default=True,
    help="Also ask each state with the other styles' commands (command response): distinct = "
    "only states where two styles' planner futures differ by >= 0.3 m ADE.",
)
@click.option(
    "--counterfactual-limit",
    type=click.IntRange(0),
    default=None,
    help="At most N states get counterfactual queries (4 extra requests each; for paid endpoints).",
)
@click.option(
    "--style-filters",
    type=_File(),
    default=None,
    help="style_filters.json of another export, for an export without a training split "
    "(style adherence needs the training split's per-style Gaussians).",
)
@click.option(
    "--rescore",
    is_flag=True,
    help="Re-parse the raw answers already in RUN_DIR (after a parser change) and score them "
    "again; the model is asked nothing.",
)
def eval_cmd(
    export_dir,
    split,
    model,
    out,
    limit,
    concurrency,
    base_url,
    api_key_env,
    temperature,
    max_tokens,
    timeout,
    max_retries,
    rate_limit,
    device,
    dtype,
    counterfactual,
    counterfactual_limit,
    style_filters,
    rescore,
) -> None:
    """Run MODEL on a split of EXPORT_DIR, then score it: metrics.json, report.md, figures/.

    Each queried state is asked once per style command (--counterfactual), so the report can
    say whether the answer follows the command (command response, docs/evaluation.md)."""
    from stylevla.eval.cli_glue import check_style_filters, runner_from_options
    from stylevla.eval.evaluate import evaluate_run
    from stylevla.eval.report import empty_column_notes
    from stylevla.eval.run import run_predictions
    from stylevla.eval.runners.openai_runner import EndpointError

    try:
        if style_filters is not None:
            check_style_filters(style_filters)
    except ValueError as exc:
        _fail(f"--style-filters: {exc}")
    _check_split(export_dir, split)
    if rescore:
        _rescore(out, export_dir, split, style_filters)
        return
    try:
        runner = runner_from_options(
            model,
            base_url,
            api_key_env,
            export_dir,
            temperature,
            max_tokens,
            timeout,
            max_retries,
            rate_limit,
            device,
            dtype,
        )
    except (ValueError, TypeError, FileNotFoundError, OSError) as exc:
        _fail(exc)
    with _progress(model, "{task.fields[failed]} failed") as progress:
        bar = progress.add_task("eval", total=None, failed=0)
        failed = {"n": 0}

        def on_progress(done, total, rec):
            failed["n"] += 0 if rec.get("ok") else 1
            progress.update(bar, completed=done, total=total, failed=failed["n"])

        def on_plan(plan):
            progress.console.print(
                f"{plan['requests']} requests to send: {plan['factual']} samples + "
                f"{plan['counterfactual']} counterfactual queries on {plan['states']} states "
                f"({counterfactual}), {plan['skipped']} already answered"
            )

        try:
            summary = run_predictions(
                export_dir,
                split,
                runner,
                out,
                limit,
                concurrency,
                on_progress,
                counterfactual=counterfactual,
                counterfactual_limit=counterfactual_limit,
                on_plan=on_plan,
            )
        except (ValueError, EndpointError) as exc:
            progress.stop()
            _fail(exc)
        finally:
            runner.close()
    metrics = evaluate_run(out, export_dir, style_filters=style_filters)
    o = metrics["overall"]
    console.print(
        f"{summary['asked']} asked, {summary['skipped']} already answered · Score {o['score']:.3f} "
        f"(aggregate form {o['score_table']:.3f}) · PSR {100 * o['psr_all']:.1f} % · MR {100 * o['mr_all']:.1f} % · "
        f"ADE {_fmt(o['ade'])} m · FDE {_fmt(o['fde'])} m · KCE {_fmt(o['kce'])} m · generated {100 * o['generation_rate']:.1f} %"
    )
    response = metrics.get("command_response")
    if response:
        m = response["model"]
        console.print(
            f"command response {_pct(m['pooled']['rate'])} % over {m['pooled']['cases']} cases "
            f"(style-blind 0 %, oracle 100 %) · effect size {_fmt(m['pooled']['effect_size'])} · "
            f"counterfactual Score {_fmt(m['counterfactual']['score'], 3)} vs factual "
            f"{_fmt(m['factual']['score'], 3)} on {response['states']} states"
        )
    for note in empty_column_notes(metrics):
        console.print(f"  empty: {note}", markup=False)
    console.print(f"report: {Path(out) / 'report.md'}")


def _rescore(out: Path, export_dir: Path, split: str, style_filters) -> None:
    """``eval --rescore``: re-parse RUN_DIR's raw answers and evaluate again."""
    from stylevla.eval.evaluate import evaluate_run
    from stylevla.eval.run import PREDICTIONS_NAME, rescore_predictions

    if not (Path(out) / PREDICTIONS_NAME).is_file():
        _fail(f"{out} has no {PREDICTIONS_NAME} to rescore; run eval without --rescore first")
    n = rescore_predictions(out, export_dir, split)
    metrics = evaluate_run(out, export_dir, style_filters=style_filters)
    console.print(
        f"{n} answers re-parsed (nothing asked) · Score {metrics['overall']['score']:.3f} · "
        f"report: {Path(out) / 'report.md'}"
    )


def _check_split(export_dir: Path, split: str) -> None:
    """Stop with one line when ``split`` of the export is missing or empty (before any write)."""
    from stylevla.eval.samples import load_samples
    from stylevla.export.llava import read_export_meta

    try:
        empty = not load_samples(export_dir, split, limit=1)
    except (OSError, ValueError) as exc:
        _fail(exc)
    if empty:
        counts = read_export_meta(export_dir).get("counts", {})
        sizes = ", ".join(f"{s} {counts.get(s, '?')}" for s in ("train", "val", "test"))
        _fail(f"the {split} split of {export_dir} has no samples ({sizes}); choose another --split")


def _pct(x) -> str:
    return "–" if x is None or x != x else f"{100 * x:.1f}"


def _fmt(x, digits: int = 2) -> str:
    return "–" if x is None or x != x else f"{x:.{digits}f}"


class _DriveModelOption(click.Option):
    """``drive --model``: the planner drivers and every runner the registry knows."""

    def get_help_record(self, ctx):
        from stylevla.eval.runners import RUNNER_USAGE

        forms = ["planner:STYLE|commanded (the project's planner, the reference)"]
        forms += [u for p, u in RUNNER_USAGE.items() if p != "baseline"]
        forms.append("baseline:constant-velocity|constant-acceleration|ctra")
        self.help = f"{self.help or ''} {'; '.join(forms)}.".strip()
        return super().get_help_record(ctx)


@main.command()
@click.argument("scenarios", nargs=-1, required=True)
@click.option("--model", cls=_DriveModelOption, required=True, help="Who drives; one of")
@click.option(
    "--out",
    "out",
    required=True,
    type=_Folder("drive run", output=True),
    help="DRIVE_DIR to write (resumed if it exists).",
)
@click.option(
    "--styles",
    default="all",
    show_default=True,
    help="Comma-separated styles, or all.",
)
@click.option("--view", type=click.Choice(["bev", "fpv"]), default="bev", show_default=True)
@click.option(
    "--agents",
    type=click.Choice(["replay", "reactive"]),
    default="replay",
    show_default=True,
    help="Other road users: as recorded, or IDM agents that react to the ego.",
)
@click.option(
    "--tracker",
    type=click.Choice(["perfect", "bicycle"]),
    default="perfect",
    show_default=True,
    help="How the ego follows an answer: exactly, or a kinematic bicycle with a controller.",
)
@click.option(
    "--max-seconds",
    type=click.FloatRange(0, min_open=True),
    default=60.0,
    show_default=True,
    help="Time limit of an episode in simulated seconds.",
)
@click.option(
    "--held-out-commands",
    is_flag=True,
    help="Command the styles with the held-out paraphrases (never in a training export).",
)
@click.option("--no-animations", is_flag=True, help="Do not write the episodes' BEV animations.")
@click.option(
    "--planner-prediction",
    type=click.Choice(OBSTACLE_PREDICTIONS),
    default="log",
    show_default=True,
    help="For a planner: model, what it checks its candidates against: the recorded futures "
    "of the other road users, or their present moved on at constant velocity (as build "
    "--prediction); the reference planner always uses the log.",
)
@click.option(
    "--planner-prediction-headway",
    type=click.FloatRange(0),
    default=1.0,
    show_default=True,
    help="Its headway in seconds (as build --prediction-headway).",
)
@click.option(
    "--reference",
    "reference_dir",
    type=_Folder("drive run"),
    default=None,
    help="A planner:commanded DRIVE_DIR of the same scenarios and options: its episodes are the "
    "reference (progress, style order) instead of driving the planner again.",
)
@click.option(
    "--workers",
    type=click.IntRange(0, 512),
    default=None,
    help="Worker processes (default: CPU count; 0 runs in this process, without the limits).",
)
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--ray-address", default=None, help="Address of a running Ray cluster.")
@click.option(
    "--seed", type=int, default=0, show_default=True, help="Seed of synthetic:N and the commands."
)
@click.option(
    "--limit", type=click.IntRange(1), default=None, help="Drive at most N scenario files."
)
@click.option(
    "--time-limit",
    type=click.FloatRange(0, min_open=True),
    default=600.0,
    show_default=True,
    help="Wall-clock limit per episode in seconds (a worker past it is killed, the episode "
    "recorded in failures.jsonl).",
)
@click.option("--base-url", default=None, help="OpenAI-compatible endpoint (openai: models).")
@click.option(
    "--api-key-env",
    default=DEFAULT_API_KEY_ENV,
    show_default=True,
    help="Environment variable with the API key (never written anywhere).",
)
@click.option("--temperature", type=float, default=None)
@click.option("--max-tokens", type=click.IntRange(1), default=None)
@click.option("--timeout", type=float, default=None, help="Seconds per request (openai:).")
@click.option("--device", default=None, help="torch device for hf: models.")
@click.option("--dtype", default=None, help="torch dtype for hf: models, e.g. bfloat16.")
def drive(
    scenarios,
    model,
    out,
    styles,
    view,
    agents,
    tracker,
    max_seconds,
    held_out_commands,
    no_animations,
    planner_prediction,
    planner_prediction_headway,
    reference_dir,
    workers,
    executor,
    ray_address,
    seed,
    limit,
    time_limit,
    base_url,
    api_key_env,
    temperature,
    max_tokens,
    timeout,
    device,
    dtype,
) -> None:
    """Let MODEL drive every episode of SCENARIOS in every style, closed loop, and score it.

    SCENARIOS as for build (files, folders, synthetic:N[:SEED], bundled). Every 0.5 s the view is
    rendered from the ego's actual state, the prompt written as the export writes it, the answer
    parsed and followed for 0.5 s. Writes episodes.jsonl, metrics.json, report.md and an
    animation per episode; rerunning the same command resumes (docs/closed_loop.md).
    """
    from rich.markup import escape

    from stylevla.drive.loop import DriveConfig
    from stylevla.drive.policy import PLANNER_PREFIX
    from stylevla.drive.run import DriveError
    from stylevla.drive.run import drive as drive_run
    from stylevla.styles import STYLES, parse_styles

    try:
        style_tuple = STYLES if styles.strip().lower() == "all" else parse_styles(styles)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--styles") from exc
    config = DriveConfig(
        view=view,
        agents=agents,
        tracker=tracker,
        max_seconds=max_seconds,
        held_out_commands=held_out_commands,
        seed=seed,
        animate=not no_animations,
        planner_prediction=planner_prediction,
        planner_prediction_headway_s=planner_prediction_headway,
    )
    if planner_prediction != "log" and not model.startswith(f"{PLANNER_PREFIX}:"):
        raise click.UsageError(f"--planner-prediction applies to {PLANNER_PREFIX}: models only")
    options = {"base_url": base_url, "api_key_env": api_key_env}
    for key, value in (
        ("temperature", temperature),
        ("max_tokens", max_tokens),
        ("timeout", timeout),
        ("device", device),
        ("dtype", dtype),
    ):
        if value is not None:
            options[key] = value
    workers = (os.cpu_count() or 1) if workers is None else workers
    bars: dict = {}
    failed = {"n": 0}

    def on_progress(line, i, n):
        if "bar" not in bars:  # started once the run is planned: errors before it print alone
            progress = _progress("drive", "episodes · {task.fields[failed]} failed")
            progress.start()
            bars["bar"] = (progress, progress.add_task("drive", total=n, failed=0))
        progress, bar = bars["bar"]
        if line is not None and "failed" in line:
            failed["n"] += 1
            progress.console.print(
                f"[yellow]failed[/] {escape(line['id'])}: {escape(line['failed'])}",
                emoji=False,
                highlight=False,
            )
        progress.update(bar, completed=i, total=n, failed=failed["n"])

    try:
        summary = drive_run(
            list(scenarios),
            model,
            out,
            config,
            style_tuple,
            workers=workers,
            executor=executor,
            ray_address=ray_address,
            limit=limit,
            runner_options=options,
            time_limit_s=time_limit,
            on_progress=on_progress,
            reference_dir=reference_dir,
        )
    except DriveError as exc:
        _fail(exc)
    finally:
        for progress, _ in bars.values():
            progress.stop()
    o = summary.metrics.get("overall") or {}
    console.print(
        f"{summary.driven} episodes driven, {summary.skipped_existing} already done, "
        f"{len(summary.failed)} failed in {summary.seconds:.1f} s · goal {_pct(o.get('goal_rate'))} % · "
        f"collision {_pct(o.get('collision_rate'))} % · off-road {_pct(o.get('off_road_rate'))} % · "
        f"CL score {_fmt(o.get('score'), 3)}",
        highlight=False,
    )
    for source, reason in summary.failed:
        console.print(f"  [yellow]failed[/] {escape(source)}: {escape(reason)}", highlight=False)
    console.print(f"report: {Path(out) / 'report.md'}")
    if summary.stopped is not None:
        sys.exit(128 + summary.stopped)
    if summary.driven == 0 and summary.skipped_existing == 0:
        err.print("error: no episode could be driven (reasons above and in failures.jsonl)")
        sys.exit(1)


@main.command()
@click.option("--model", cls=_ModelOption, required=True, help="One of")
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Bind address (localhost unless told otherwise).",
)
@click.option("--port", type=int, default=8000, show_default=True)
@click.option(
    "--export-dir",
    type=_Folder("export"),
    default=None,
    help="Needed by baseline:ground-truth.",
)
@click.option("--base-url", default=None)
@click.option("--api-key-env", default=DEFAULT_API_KEY_ENV, show_default=True)
@click.option("--max-tokens", type=click.IntRange(1), default=None)
@click.option("--device", default=None)
@click.option("--dtype", default=None)
@click.option(
    "--max-body-mb",
    type=click.FloatRange(0.001, 1024),
    default=8.0,
    show_default=True,
    help="Largest request body (MB); bigger requests get 413.",
)
@click.option(
    "--max-image-mp",
    type=click.FloatRange(0.001, 1000),
    default=16.0,
    show_default=True,
    help="Largest image (megapixels), checked from its header before decoding; bigger: 400.",
)
def serve(
    model,
    host,
    port,
    export_dir,
    base_url,
    api_key_env,
    max_tokens,
    device,
    dtype,
    max_body_mb,
    max_image_mp,
) -> None:
    """Serve MODEL on an OpenAI-compatible /v1/chat/completions endpoint."""
    from stylevla.eval.cli_glue import main_serve

    main_serve(
        model,
        host,
        port,
        export_dir,
        base_url,
        api_key_env,
        max_tokens=max_tokens,
        device=device,
        dtype=dtype,
        max_body_bytes=int(max_body_mb * 2**20),
        max_image_pixels=int(max_image_mp * 1_000_000),
    )


class _RunFolder(_Folder):
    """An evaluation run or a drive run (``stylevla report`` takes both)."""

    def __init__(self) -> None:
        super().__init__("evaluation run")

    def convert(self, value, param, ctx) -> Path:
        from stylevla import folders

        if folders.is_kind(value, folders.DRIVE):
            return Path(value)
        return super().convert(value, param, ctx)


@main.command()
@click.argument("run_dirs", nargs=-1, required=True, type=_RunFolder())
@click.option(
    "--out", "out", required=True, type=_Folder("report", output=True), help="REPORT_DIR to write."
)
def report(run_dirs, out) -> None:
    """Put evaluated runs side by side: the paper's table columns, per style, figures (md, CSV, JSON).

    Drive runs (stylevla drive) among RUN_DIRS get a closed-loop section beside the open-loop rows."""
    import json

    from stylevla import folders
    from stylevla.eval.evaluate import compare_runs
    from stylevla.eval.run import META_NAME

    drive_dirs = [d for d in run_dirs if folders.is_kind(d, folders.DRIVE)]
    run_dirs = [d for d in run_dirs if d not in drive_dirs]
    if drive_dirs:
        from stylevla.drive.report import compare_drives

        try:
            console.print(f"report: {compare_drives(drive_dirs, run_dirs, out)}")
        except (OSError, ValueError) as exc:
            _fail(exc)
        return
    for run_dir in run_dirs:  # a run cut short by its endpoint has nothing to score yet
        meta_path = run_dir / META_NAME
        meta = json.loads(meta_path.read_text(encoding="utf-8")) if meta_path.is_file() else {}
        stopped = (meta.get("sessions") or [{}])[-1].get("endpoint_error")
        if stopped:
            _fail(
                f"{run_dir}: its last eval stopped on an endpoint error; rerun that eval "
                f"to finish it ({stopped})"
            )
    try:
        console.print(f"report: {compare_runs(list(run_dirs), out)}")
    except (OSError, ValueError) as exc:
        _fail(exc)


@main.command()
@click.argument("folders_", metavar="FOLDER...", nargs=-1, required=True)
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Bind address (localhost unless told otherwise).",
)
@click.option("--port", type=click.IntRange(0, 65535), default=8050, show_default=True)
def view(folders_, host, port) -> None:
    """Look at datasets, exports, evaluation runs and drive runs in a local web page.

    FOLDER...: DATA_DIR, EXPORT_DIR, RUN_DIR or DRIVE_DIR, any number; the export a run was
    scored against and the dataset an export came from are opened with them. Read-only.
    """
    from stylevla import folders
    from stylevla.extras import require

    require("fastapi")  # the [serve] extra: one line saying so when it is missing
    from stylevla.view.catalog import open_folders
    from stylevla.view.server import serve

    try:
        catalog = open_folders(list(folders_))
    except folders.FolderError as exc:
        _fail(exc)
    for f in catalog.folders.values():
        via = f" (named by {catalog.folders[f.linked_from].name})" if f.linked_from else ""
        console.print(f"{f.kind}: {f.path}{via}", soft_wrap=True, highlight=False)
    for problem in catalog.problems:
        err.print(f"note: {problem}", soft_wrap=True, highlight=False)
    console.print(f"stylevla view on http://{host}:{port}/ (read-only; Ctrl+C stops it)")
    serve(catalog, host, port)


@main.command()
@_config_option("YAML config, e.g. configs/train/qwen3vl_4b_bev.yaml.")
@click.argument("overrides", nargs=-1)
@click.option(
    "--deepspeed",
    type=_File(),
    default=None,
    help="DeepSpeed JSON, e.g. configs/deepspeed/zero2.json.",
)
def train(config_path: Path, overrides, deepspeed) -> None:
    """Fine-tune a VLM with the hybrid loss (CE + REG + PIKC); OVERRIDES are key=value.

    Resume with resume_from_checkpoint=PATH|last. Multi-GPU:
    accelerate launch --config_file configs/accelerate/ddp.yaml -m stylevla train --config ...
    """
    from contextlib import nullcontext

    from stylevla.experiments.runs import main_train
    from stylevla.train.config import is_compact, load_config_dict

    try:
        data = load_config_dict(config_path, list(overrides))
        _check_training_folders(data, data.get("out_dir"))
        compact = is_compact(data)
        # the compact trainer reports per step; the HF Trainer draws its own bar
        bar = _progress("train", "loss {task.fields[loss]}") if compact else nullcontext()
        with bar as progress:
            task = None

            def on_step(step, total, logs):
                nonlocal task
                if task is None:
                    task = progress.add_task("train", total=total, completed=step, loss="-")
                loss = logs.get("loss_total")
                progress.update(task, completed=step, loss=f"{loss:.4f}" if loss else "-")

            run_dir = main_train(
                config_path,
                list(overrides),
                deepspeed=deepspeed,
                progress=on_step if compact else None,
            )
    except (ValueError, KeyError, ImportError, FileNotFoundError) as exc:
        _fail(exc)
    console.print(f"run: {run_dir} (checkpoints, train_log.jsonl, train_dynamics.png)")


def _check_training_folders(data: dict, out_dir) -> None:
    """The config's ``export_dir`` must be an export and ``out_dir`` (the run, or the ablation
    folder) writable as one; ``FolderError`` naming the key otherwise (before any write)."""
    from stylevla import folders

    if data.get("export_dir"):
        try:
            folders.require(data["export_dir"], folders.EXPORT)
        except folders.FolderError as exc:
            raise folders.FolderError(f"export_dir: {exc}") from None
    if out_dir:
        try:
            folders.check_output(out_dir, folders.TRAIN_RUN)
        except folders.FolderError as exc:
            raise folders.FolderError(f"out_dir: {exc}") from None


@main.command()
@_config_option("Training config YAML (VLM or compact).")
@click.option(
    "--variants",
    required=True,
    help="Comma-separated loss variants: ce,ce+reg,ce+reg+pikc (VLM) or reg,reg+pikc (compact).",
)
@click.option(
    "--subsets",
    default=None,
    help="Comma-separated training-set sizes for a data-scaling study (default: all data).",
)
@click.option(
    "--out",
    "out",
    type=_Folder(None, output=True),
    default=None,
    help="ABLATION_DIR (default: the config's out_dir/ablation).",
)
@click.option("--split", type=click.Choice(["val", "test"]), default="test", show_default=True)
@click.option("--limit", type=int, default=None, help="Evaluate only the first N samples.")
@click.option("--max-tokens", type=int, default=None, help="Token budget of VLM answers.")
@click.argument("overrides", nargs=-1)
def ablate(config_path, variants, subsets, out, split, limit, max_tokens, overrides) -> None:
    """Train each loss variant (× data subset) with the same seed and data order, evaluate
    each with the harness, and write one table and figure. OVERRIDES are key=value."""
    from stylevla.experiments.ablate import run_ablation
    from stylevla.train.config import load_config_dict

    names = [v.strip() for v in variants.split(",") if v.strip()]
    try:
        _check_training_folders(load_config_dict(config_path, list(overrides)), None)
    except ValueError as exc:
        _fail(exc)
    try:
        sizes = [None] if not subsets else [int(x) for x in subsets.split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(
            "expected integers, e.g. 4500,20000", param_hint="--subsets"
        ) from None
    try:
        path = run_ablation(
            config_path,
            names,
            sizes,
            list(overrides),
            out,
            split=split,
            limit=limit,
            max_tokens=max_tokens,
            on_stage=lambda msg: console.print(f"[bold]ablate:[/] {msg}"),
        )
    except (ValueError, KeyError, ImportError, FileNotFoundError) as exc:
        _fail(exc)
    console.print(f"ablation: {path}")


@main.command()
@click.argument("checkpoint", type=_Folder("LoRA checkpoint"))
@click.option(
    "--out",
    "out",
    required=True,
    type=_Folder(None, output=True),
    help="MERGED_DIR for vLLM / LMDeploy.",
)
def merge(checkpoint: Path, out: Path) -> None:
    """Merge a checkpoint's LoRA adapter into its base model (servable by vLLM / LMDeploy)."""
    from stylevla.experiments.runs import main_merge

    console.print(f"merged model: {main_merge(checkpoint, out)}")


@main.group()
def prompt() -> None:
    """Prompt tools: optimise the instruction wording with DSPy."""


@prompt.command("optimize")
@click.argument("export_dir", type=_Folder("export"))
@click.option("--model", required=True, help="Model name served by the endpoint.")
@click.option(
    "--base-url", required=True, help="OpenAI-compatible endpoint, e.g. http://127.0.0.1:8000/v1"
)
@click.option(
    "--api-key-env",
    default=DEFAULT_API_KEY_ENV,
    show_default=True,
    help="Environment variable holding the API key (never written anywhere).",
)
@click.option(
    "--dev",
    type=click.IntRange(1),
    default=16,
    show_default=True,
    help="Samples of llava_val.json to score on.",
)
@click.option(
    "--trials",
    type=click.IntRange(1),
    default=4,
    show_default=True,
    help="New instructions proposed per round.",
)
@click.option(
    "--depth", type=click.IntRange(1), default=1, show_default=True, help="Rounds of proposals."
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--view", type=click.Choice(["bev", "fpv"]), default="bev", show_default=True)
@click.option("--no-image", is_flag=True, help="Text-only endpoint.")
@click.option(
    "--out",
    required=True,
    type=_File(output=True),
    help="Template JSON to write (use with `export --template`).",
)
def prompt_optimize(
    export_dir, model, base_url, api_key_env, dev, trials, depth, seed, view, no_image, out
) -> None:
    """Optimise the instruction with DSPy (COPRO) on a dev split, scored by the trajectory metrics."""
    from stylevla.eval.prompt_opt import main_optimize

    try:
        r = main_optimize(
            export_dir,
            out,
            model,
            base_url,
            api_key_env,
            view,
            dev,
            trials,
            seed,
            depth=depth,
            with_image=not no_image,
        )
    except (ValueError, RuntimeError) as exc:
        _fail(exc)
    console.print(
        f"score {r['baseline_score']:.3f} -> {r['best_score']:.3f} ({r['n_candidates']} candidates, {r['lm_calls']} LM calls); template: {out}"
    )
    if r["optimizer_error"]:
        err.print(f"[yellow]COPRO stopped early:[/] {r['optimizer_error']}")


if __name__ == "__main__":
    main()
