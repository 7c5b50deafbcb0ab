"""Command-line interface: thin wrappers that parse arguments, call the public API and print."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from typer.core import TyperCommand

from omnifault.campaign.cluster import CONNECT_TIMEOUT_S

if TYPE_CHECKING:
    from omnifault.model import RobotParams

#: Figure formats of ``omnifault campaign`` and ``omnifault report`` (those of omnifault.viz).
FIGURE_FORMATS = ("png", "svg", "pdf")

app = typer.Typer(
    name="omnifault",
    help="Fault-tolerant navigation of omnidirectional mobile robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # help texts are plain text: units such as [m] and [s] are not rich markup
    rich_markup_mode=None,
)
bench_app = typer.Typer(
    help="Benchmarks that measure and print figures.", no_args_is_help=True, rich_markup_mode=None
)
app.add_typer(bench_app, name="bench")


def fail(message: str, code: int = 2) -> None:
    """Print a clear error (no traceback) and exit."""
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code)


# --- analysis: omnifault lie -------------------------------------------------------------


@app.command("lie")
def lie_command(
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per mode."),
    wheels: int | None = typer.Option(
        None, "--wheels", help="Number of evenly spaced wheels N (>= 3; default 3)."
    ),
    radius: float | None = typer.Option(None, "--radius", help="Wheel radius r [m] (> 0)."),
    body_radius: float | None = typer.Option(
        None, "--body-radius", help="Body radius L, centre to wheel contact [m] (> 0)."
    ),
    angles: str | None = typer.Option(
        None, "--angles", help="Wheel angles in degrees, comma separated (overrides --wheels)."
    ),
    preset: str | None = typer.Option(
        None, "--preset", help="Named geometry: omni3, omni4-plus, omni4-x, mecanum4."
    ),
    lx: float | None = typer.Option(None, "--lx", help="Half wheelbase [m] (mecanum4)."),
    ly: float | None = typer.Option(None, "--ly", help="Half track [m] (mecanum4)."),
    kinds: str | None = typer.Option(
        None, "--kinds",
        help="Kinds each failed wheel takes, comma separated: locked, free (default: locked; "
        "locked,free with --preset).",
    ),
    max_failed: int = typer.Option(
        2, "--max-failed", help="Analyse every set of up to this many failed wheels."
    ),
    check: bool = typer.Option(
        True, "--check/--no-check", help="Cross-check each mode numerically on 73 headings."
    ),
) -> None:
    """Lie algebra rank condition (controllability) of every fault mode."""
    import json

    from omnifault.analysis import analyse_modes, numeric_check

    try:
        params = _lie_params(wheels, radius, body_radius, angles, preset, lx, ly)
        kind_list = [k.strip() for k in (kinds or "").split(",") if k.strip()] or (
            ["locked", "free"] if preset is not None else ["locked"]
        )
        results = analyse_modes(params, max_failed=max_failed, kinds=kind_list)
    except ValueError as exc:
        fail(str(exc))
        return
    checks = (
        [numeric_check(params, m.failed_wheels, free=m.free_wheels) for m in results]
        if check else []
    )

    if as_json:
        out = []
        for k, m in enumerate(results):
            d = m.to_dict()
            if checks:
                c = checks[k]
                d["numeric_check"] = {
                    "n_phi": int(c.phis.size),
                    "ranks": sorted({int(v) for v in c.ranks}),
                    "max_det_error": float(abs(c.dets - c.det_value).max()),
                    "field_error": c.field_error,
                    "bracket_error": c.bracket_error,
                    "agrees": c.agrees,
                }
            out.append(d)
        typer.echo(json.dumps(out, indent=2))
        return

    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    angles_deg = ", ".join(f"{a:g}" for a in params.wheel_angles_deg)
    where = (
        f"at [{angles_deg}] deg" if params.wheels is None
        else f"({preset or 'wheel list'}, contacts at [{angles_deg}] deg)"
    )
    table = Table(
        title=(
            f"Lie algebra rank condition: {params.n_wheels} wheels {where}, "
            f"r = {params.wheel_radius:g} m, L = {params.body_radius:g} m"
        ),
        box=box.SIMPLE_HEAD,
    )
    table.add_column("mode", no_wrap=True)
    table.add_column("basis", no_wrap=True)
    table.add_column("rank", justify="right")
    table.add_column("det(basis)", no_wrap=True)
    table.add_column("value", justify="right", no_wrap=True)
    table.add_column("LARC")
    if checks:
        table.add_column("grid")
    for k, m in enumerate(results):
        row = [
            str(m.mode),
            escape(" ".join(m.basis) or "-"),
            str(m.rank),
            escape(m.det_expr),
            f"{m.det_value:.3g}",
            "[green]yes[/green]" if m.controllable else "[red]no[/red]",
        ]
        if checks:
            row.append("ok" if checks[k].agrees else "[red]MISMATCH[/red]")
        table.add_row(*row)
    console = Console()
    console.print(table)
    console.print(
        "LARC: rank 3 and det(basis) free of phi, i.e. controllable at every heading. "
        + (
            f"grid: the model's fields and their brackets, by algorithmic differentiation, "
            f"give the same rank and determinant at {checks[0].phis.size} headings."
            if checks
            else ""
        ),
        soft_wrap=False,
    )
    for m in results:
        if m.brackets:
            console.print(escape(f"mode {m.mode}: " + "; ".join(m.bracket_fields)), soft_wrap=True)

def _lie_params(
    wheels: int | None,
    radius: float | None,
    body_radius: float | None,
    angles: str | None,
    preset: str | None,
    lx: float | None,
    ly: float | None,
) -> RobotParams:
    """The geometry of ``omnifault lie``'s options (``ValueError`` names a bad one)."""
    from omnifault.model import RobotParams

    if preset is not None:
        if wheels is not None or angles is not None:
            raise ValueError("--preset sets the wheels: give it without --wheels and --angles")
        given = {"wheel_radius": radius, "body_radius": body_radius, "lx": lx, "ly": ly}
        return RobotParams.preset(preset, **{k: v for k, v in given.items() if v is not None})
    if lx is not None or ly is not None:
        raise ValueError("--lx and --ly go with --preset mecanum4")
    r = 0.05 if radius is None else radius
    L = 0.20 if body_radius is None else body_radius
    if angles is not None:
        try:
            degs = [float(a) for a in angles.split(",") if a.strip()]
        except ValueError:
            raise ValueError(
                f"--angles must be comma-separated numbers in degrees, got {angles!r}"
            ) from None
        return RobotParams.from_degrees(degs, wheel_radius=r, body_radius=L)
    return RobotParams.regular(3 if wheels is None else wheels, wheel_radius=r, body_radius=L)


# --- benchmarks: omnifault bench NAME [ARGS] (launchers of the scripts in benchmarks/) -----

#: ``omnifault bench NAME`` -> ``benchmarks/<script>`` of the source repository.
BENCHMARKS: dict[str, tuple[str, str]] = {
    "nmpc": ("nmpc.py", "NMPC solve times: structured SQP vs CasADi + Ipopt vs do-mpc."),
    "fdi": ("fdi.py", "Fault detection and isolation: delays vs the bound, false alarms, cost."),
    "mission": ("mission.py", "Wall time of a 60 s mission and the loop's overhead."),
    "campaign": ("campaign.py", "Campaign throughput with local workers."),
    "mujoco-missions": ("mujoco_missions.py", "Every built-in mission on both plants."),
    "mujoco-validation": ("mujoco_validation.py", "MuJoCo plant: slip, transients, faults."),
    "robustness": ("robustness.py", "Detector and controller off-model, over an error grid."),
    "mujoco-rollers": (
        "mujoco_rollers.py", "Roller wheel model against the capsule one: tables, missions, cost."
    ),
    "mcap": ("mcap_overhead.py", "What writing run.mcap adds to a 60 s mission's wall time."),
    "moving-obstacles": (
        "moving_obstacles.py",
        "Moving obstacles: the campaign with and without prediction, solve time, unavoidable.",
    ),
    "active-diagnosis": (
        "active_diagnosis.py",
        "Self-test in place over a fault and plant grid; blind start of a passive mission.",
    ),
    "four-wheels": (
        "four_wheels.py",
        "Four-wheel bases: every single and double fault, healthy hours, solve time vs omni3.",
    ),
}


def benchmarks_dir() -> Path | None:
    """The source repository's ``benchmarks/`` (``$OMNIFAULT_BENCHMARKS`` overrides)."""
    import os

    env = os.environ.get("OMNIFAULT_BENCHMARKS")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "benchmarks" / "nmpc.py").is_file() and (parent / "src").is_dir():
            return parent / "benchmarks"
    return None


def launch_benchmark(script: str, args: list[str]) -> None:
    """Run ``benchmarks/<script>`` with this Python and exit with its exit code."""
    import subprocess
    import sys

    root = benchmarks_dir()
    path = None if root is None else root / script
    if path is None or not path.is_file():
        fail(
            f"benchmarks/{script} was not found: the benchmarks ship with the source repository "
            "(benchmarks/ beside src/); run from a checkout or set OMNIFAULT_BENCHMARKS"
        )
        return
    raise typer.Exit(subprocess.run([sys.executable, str(path), *args], check=False).returncode)


def _bench_command(name: str, script: str, help_text: str) -> None:
    @bench_app.command(
        name,
        help=f"{help_text} Runs benchmarks/{script}; arguments are passed on (try --help).",
        context_settings={"allow_extra_args": True, "ignore_unknown_options": True,
                          "help_option_names": []},  # fmt: skip
        add_help_option=False,
    )
    def command(ctx: typer.Context) -> None:
        launch_benchmark(script, list(ctx.args))


for _name, (_script, _help) in BENCHMARKS.items():
    _bench_command(_name, _script, _help)


# --- sim: omnifault run / reproduce-paper / scenarios / scenario show --------------------

scenario_app = typer.Typer(
    help="Show built-in scenarios.", no_args_is_help=True, rich_markup_mode=None
)
app.add_typer(scenario_app, name="scenario")


def _load(name_or_path: str) -> Any:
    from omnifault.config import ScenarioError, load_scenario

    try:
        return load_scenario(name_or_path)
    except ScenarioError as err:
        fail(str(err))


def _print_metrics(rows: list[dict[str, Any]]) -> None:
    """One column per run, one row per metric (fits a narrow terminal)."""
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    from omnifault.sim.metrics import format_value as f

    table = Table(title=Text(f"omnifault run: {rows[0]['scenario']}"))
    table.add_column("metric")
    for m in rows:
        table.add_column(Text(m["controller"]))
    lines: list[tuple[str, Any]] = [
        ("status", lambda m: m["status"]),
        ("waypoints", lambda m: f"{m['waypoints_reached']}/{m['waypoints_total']}"),
        ("time to goal [s]", lambda m: f(m["time_to_goal_s"], 1)),
        ("faults", lambda m: ", ".join(
            f"wheel {x['wheel']} {x['kind']} @ {x['time_s']:g} s" for x in m["faults"]) or "none"),
        ("detected", lambda m: {True: f"wheel {m['detection']['wheel']}", False: "no",
                                None: "n/a"}[m["detection"]["detected"]]),
        ("delay / bound [s]", lambda m: f"{f(m['detection']['delay_s'])} / "
            f"{f(m['detection']['bound_s'])}"),
        ("false alarms", lambda m: str(m["detection"]["false_alarms"])),
        ("tracking RMSE [m]", lambda m: f(m["tracking_rmse_m"], 3)),
        ("min clearance [m]", lambda m: f(m["min_clearance_m"], 3)),
        ("collisions", lambda m: str(m["collisions"])),
        ("solve median/p95/max [ms]", lambda m: "/".join(
            f(m["solver"][k]) for k in ("median_ms", "p95_ms", "max_ms"))),
        ("solver failures/fallbacks", lambda m: f"{m['solver']['failures']}/"
            f"{m['solver']['fallbacks']}"),
        ("wall time [s]", lambda m: f(m["wall_time_s"])),
    ]
    for label, get in lines:
        # Text, not markup: units in brackets ([s], [m]) are printed as they are
        table.add_row(Text(label), *(Text(get(m)) for m in rows))
    Console().print(table)


def _bar(label: str) -> Any:
    """A transient progress bar on stderr with ``label`` printed as it is (no markup)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn

    console = Console(stderr=True)
    bar = Progress(TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(),
                   transient=True, console=console, disable=not console.is_terminal)  # fmt: skip
    task = bar.add_task(escape(label), total=None)

    def advance(k: int, total: int) -> None:
        bar.update(task, completed=k, total=total)

    return bar, advance


@app.command("run")
def run_cmd(
    scenario: str = typer.Argument(..., help="Built-in scenario name or YAML path."),
    out: Path | None = typer.Option(None, "--out", help="Write metrics, trajectory, figures."),
    seed: int | None = typer.Option(None, "--seed", help="Noise seed (default: scenario's)."),
    fault: list[str] | None = typer.Option(
        None, "--fault", help="Replace the faults: WHEEL@TIME[:KIND[=VALUE]] (repeatable)."
    ),
    no_fault: bool = typer.Option(False, "--no-fault", help="Run without any fault."),
    controller: list[str] | None = typer.Option(
        None, "--controller", help="fault-aware | oracle | unaware (repeatable to compare)."
    ),
    no_plots: bool = typer.Option(False, "--no-plots", help="Skip the figures."),
    animate: bool = typer.Option(False, "--animate", help="Also write an animation (GIF/MP4)."),
    fmt: str = typer.Option("png", "--format", help="Figure format: png | svg | pdf."),
    mcap: bool = typer.Option(
        False, "--mcap", help="Also write run.mcap (ROS 2 topics, for Foxglove) into --out."
    ),
    live: bool = typer.Option(
        False, "--live", help="Serve the topics live to Foxglove (ws://localhost:PORT)."
    ),
    port: int = typer.Option(8765, "--port", help="With --live: WebSocket port (1-65535)."),
    speed: float = typer.Option(
        1.0, "--speed", help="With --live: simulated seconds per wall-clock second (> 0)."
    ),
) -> None:
    """Run one mission (or one per controller) and print a summary."""
    from omnifault.config import ScenarioError, check_output_dir, with_overrides
    from omnifault.sim import CONTROLLERS, Simulator

    sc = _load(scenario)
    try:
        sc = with_overrides(sc, faults=fault, no_fault=no_fault, seed=seed)
        if out is not None:
            check_output_dir(out)
    except ScenarioError as err:
        fail(str(err))
    ctrls = controller or ["fault-aware"]
    for c in ctrls:
        if c not in CONTROLLERS:
            fail(f"--controller must be one of {', '.join(CONTROLLERS)}; got {c!r}")
    if fmt not in ("png", "svg", "pdf"):
        fail(f"--format must be png, svg or pdf; got {fmt!r}")
    if mcap and out is None:
        fail("--mcap writes run.mcap into the output directory: give --out DIR")
    server = _live_server(port, speed) if live else None
    sim = Simulator()
    rows = []
    try:
        for c in ctrls:
            observers = _live_observers(server, c, sc)
            bar, advance = _bar(f"{sc.name} [{c}]")
            try:
                with bar:
                    res = sim.run(sc, controller=c, progress=advance, bound=True,
                                  observers=observers)  # fmt: skip
            except (MemoryError, ValueError, RuntimeError) as err:
                fail(f"{sc.name} [{c}]: {err}")
            rows.append(res.metrics.to_dict())
            if out is not None:
                target = out / c if len(ctrls) > 1 else out
                _save_run(res, target, figures=not no_plots, fmt=fmt, animate=animate, mcap=mcap)
    finally:
        if server is not None:
            server.stop()
    _print_metrics(rows)


def _self_test_lines(sc: Any, r: Any) -> list[str]:
    """The self-test report on one screen."""
    f = ", ".join(f"wheel {x.wheel} {x.kind.value}" for x in sc.faults if x.time == 0.0)
    verdict = r.verdict if r.wheel is None else f"{r.verdict}: wheel {r.wheel} {r.kind}"
    conf = "" if r.kind_confidence is None else f" (kind confidence {r.kind_confidence:.2f})"
    dec = "not reached" if r.decided_s is None else f"{r.decided_s:.1f} s"
    lines = [
        f"omnifault selftest: {sc.name} (plant {sc.plant.type}; faults at t = 0: {f or 'none'})",
        f"verdict            {verdict}{conf}",
        f"decided after      {dec} (manoeuvre and rest {r.duration_s:.1f} s)",
        f"excursion (true)   {100 * (r.true_max_displacement_m or 0.0):.1f} cm, "
        f"{r.true_max_heading_deg or 0.0:.1f} deg",
        f"excursion (est.)   {100 * r.max_displacement_m:.1f} cm, {r.max_heading_deg:.1f} deg",
        "evidence [nats]    " + ", ".join(f"{k} {v:.1f}" for k, v in r.divergence.items())
        + f" (a decision needs {r.needed:.1f})",
    ]
    if r.verdict == "healthy" and r.resolution_gamma is not None:
        lines.append(f"resolution         a wheel below {r.resolution_gamma:.2f} of its command "
                     "would have shown")  # fmt: skip
    lines.append("probabilities      " + ", ".join(
        f"{k} {v:.3f}" for k, v in r.probabilities.items()))  # fmt: skip
    return lines


@app.command("selftest")
def selftest_cmd(
    scenario: str = typer.Argument(..., help="Built-in scenario name or YAML path."),
    fault: list[str] | None = typer.Option(
        None, "--fault",
        help="Replace the faults: WHEEL[:KIND[=VALUE]] at t = 0, or WHEEL@TIME[:KIND[=VALUE]] "
        "(repeatable).",
    ),
    no_fault: bool = typer.Option(False, "--no-fault", help="Run without any fault."),
    seed: int | None = typer.Option(None, "--seed", help="Noise seed (default: scenario's)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Run the probing self-test in place on the scenario's robot and print the report."""
    import json

    from omnifault.config import ScenarioError, with_overrides
    from omnifault.sim import self_test

    sc = _load(scenario)
    specs = [f if "@" in f else "{}@0{}".format(*_split_wheel(f)) for f in fault or []]
    try:
        sc = with_overrides(sc, faults=specs or None, no_fault=no_fault, seed=seed)
    except ScenarioError as err:
        fail(str(err))
    try:
        report = self_test(sc)
    except (ScenarioError, ValueError, RuntimeError) as err:
        fail(f"{sc.name}: {err}")
    if as_json:
        typer.echo(json.dumps(report.to_dict(), indent=2))
        return
    for line in _self_test_lines(sc, report):
        typer.echo(line)


def _split_wheel(spec: str) -> tuple[str, str]:
    """``"2:locked"`` -> ``("2", ":locked")``."""
    head, sep, rest = spec.partition(":")
    return head, sep + rest


def _logs_module() -> Any:
    """:mod:`omnifault.logs` with its optional dependencies, or a clear error."""
    try:
        import foxglove  # noqa: F401
        import rosbags  # noqa: F401

        import omnifault.logs as logs
    except ImportError as err:
        fail(f"--mcap and --live need the 'logs' extra (pip install omnifault[logs]): {err}")
    return logs


def _live_server(port: int, speed: float) -> Any:
    """The live view's server on ``port`` (validated; a port in use is a one-line error)."""
    logs = _logs_module()
    try:
        logs.check_port(port, allow_any=False)
    except ValueError as err:
        fail(f"--port: {err}")
    try:
        logs.check_speed(speed)
    except ValueError as err:
        fail(f"--speed: {err}")
    try:
        server = logs.LiveServer(port=port, speed=speed)
    except logs.LiveServerError as err:
        fail(str(err))
    typer.echo(f"live view: {server.url} (Foxglove: Open connection > Foxglove WebSocket; "
               f"layout: {logs.LAYOUT_FILE})")  # fmt: skip
    return server


def _live_observers(server: Any, controller: str, sc: Any) -> list[Any]:
    if server is None:
        return []
    from omnifault.sim.recording import RunRecorder

    return [RunRecorder(live=server, metadata={"controller": controller,
                                               "seed": str(sc.noise.seed)})]  # fmt: skip


def _save_run(
    res: Any, target: Path, *, figures: bool, fmt: str, animate: bool, mcap: bool = False
) -> None:
    """metrics.json, trajectory.csv, run.mcap (with the matching Foxglove layout), figures and
    the animation of one run, with progress."""
    try:
        res.save(target)
        if mcap:
            _logs_module()
            from omnifault.logs.layout import write_layout
            from omnifault.sim.recording import MCAP_NAME, write_result

            write_result(res, target / MCAP_NAME)
            write_layout(target / "foxglove_layout.json", hypotheses=res.hypotheses,
                         n_wheels=res.params.n_wheels)  # fmt: skip
        if figures:
            from omnifault.viz import save_figures

            bar, advance = _bar(f"figures of {res.controller}")
            with bar:
                save_figures(res, target, fmt=fmt, progress=advance)
        if animate:
            from omnifault.viz import animate as make_animation

            bar, advance = _bar(f"animation of {res.controller}")
            with bar:
                make_animation(res, target, progress=advance)
    except OSError as err:
        fail(f"writing {target}: {err.strerror or err}")
    typer.echo(f"wrote {target}/")


@app.command("reproduce-paper")
def reproduce_paper_cmd(
    out: Path = typer.Option(Path("out"), "--out", help="Output directory."),
    no_plots: bool = typer.Option(False, "--no-plots", help="Skip the figures."),
) -> None:
    """Modes 0-3 on `paper` and `paper-obstacles` with all three controllers; report.md."""
    from omnifault.config import ScenarioError, check_output_dir
    from omnifault.paper import reproduce_paper

    try:
        check_output_dir(out)
    except ScenarioError as err:
        fail(str(err))

    def on_run(name: str, mode: int, ctrl: str, res: Any) -> None:
        m = res.metrics
        d = m.detection.delay_s
        typer.echo(
            f"{name:16s} mode {mode} {ctrl:12s} {m.status:14s} "
            f"waypoints {m.waypoints_reached}/{m.waypoints_total}  "
            f"delay {'–' if d is None else f'{d:.2f} s'}"
        )

    rep = reproduce_paper(out, figures=not no_plots, on_run=on_run)
    typer.echo(f"wrote {rep.report_path}")


@app.command("scenarios")
def scenarios_cmd() -> None:
    """List the built-in scenarios."""
    from omnifault.config import list_scenarios, load_scenario

    for name in list_scenarios():
        desc = " ".join(load_scenario(name).description.split())
        typer.echo(f"{name:24s} {desc}")


@scenario_app.command("show")
def scenario_show_cmd(name: str = typer.Argument(..., help="Built-in name or YAML path.")) -> None:
    """Print a scenario's YAML."""
    from omnifault.config import ScenarioError, scenario_text

    try:
        _, text = scenario_text(name)
    except ScenarioError as err:
        fail(str(err))
    typer.echo(text.rstrip())


# --- campaign: omnifault campaign / campaigns / report ------------------------------------


#: Click's ``UsageError`` (bad values, unknown and missing options): the base of the
#: ``BadParameter`` that Typer exports.
_USAGE_ERROR: type[Exception] = typer.BadParameter.__mro__[1]


class OneLineUsage(TyperCommand):
    """A command whose usage errors (a bad option value, an unknown or missing option) are
    one ``error:`` line and exit code 2, like every other refusal of the command."""

    def make_context(self, info_name: str | None, args: list[str], parent: Any = None,
                     **extra: Any) -> Any:
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except _USAGE_ERROR as err:
            if type(err).__name__ == "NoArgsIsHelpError":
                raise
            message = " ".join(err.format_message().split()).rstrip(".")  # type: ignore[attr-defined]
            fail(f"{message} (see omnifault {info_name} --help)")
            raise  # pragma: no cover - fail() exits


def _campaign_lines(summary: dict) -> list[str]:
    lines = []
    for name, s in summary.get("per_controller", {}).items():
        succ = s["success"]
        ci = succ.get("ci95")
        rate = (
            f"{100 * succ['rate']:5.1f} % [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"
            if succ.get("rate") is not None and ci else "    – "
        )
        det = s["detection"]
        delay = det["delay_s"]
        med = f"{delay['median']:.2f} s" if delay.get("median") is not None else "–"
        second = det.get("second_fault_rows") or 0
        multi = (
            f"  second fault in {second} rows ({det.get('second_fault_uncontrollable', 0)} "
            "stopped uncontrollable; detections are of the first)" if second else ""
        )
        lines.append(
            f"  {name:<12} success {rate} ({succ['k']}/{succ['n']})  detection delay median "
            f"{med}  collisions {s['collisions']['k']}  errors {s['errors']}{multi}"
        )
    return lines


def _show_warning(message: Warning | str, *_: Any, **__: Any) -> None:
    typer.secho(f"warning: {' '.join(str(message).split())}", fg=typer.colors.YELLOW, err=True)


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Warnings (a plain tcp:// scheduler, a skipped journal line) as one line each."""
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        yield


def _check_campaign_options(
    replay_id: str | None, compare: str | None, fmt: str, **options: Any
) -> None:
    """Refuse, before anything is read or written, options that do not go together."""
    if fmt not in FIGURE_FORMATS:
        fail(f"--format must be {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    if compare is not None and replay_id is None:
        fail("--compare DIR needs --replay RUN_ID (it names the campaign directory whose row "
             "the replayed run is checked against)")
    if options.pop("--mcap", False) and replay_id is None:
        fail("--mcap needs --replay RUN_ID (a campaign keeps metrics, not logs, of its rows)")
    if replay_id is not None:
        for name, value in options.items():
            if value not in (None, False):
                fail(f"--replay runs one row in this process: {name} does not apply")


def _replay(campaign: Any, replay_id: str, out: str, compare: str | None, figures: bool,
            fmt: str, mcap: bool = False) -> None:
    from omnifault.campaign import replay

    results = replay(campaign, replay_id, out, compare_with=compare, figures=figures, fmt=fmt,
                     mcap=mcap)
    bad = False
    for r in results:
        status = (r.metrics or {}).get("status", "error")
        typer.echo(
            f"run {r.run} {r.controller}: seed {r.seed}, {status}"
            + (f" ({r.error})" if r.error else "") + f" -> {r.out_dir}"
        )
        if r.differences is not None:
            if r.differences:
                bad = True
                typer.echo("  differs from the campaign row: " + "; ".join(r.differences))
            else:
                typer.echo("  identical to the campaign row (wall-clock timings aside)")
    if bad:
        raise typer.Exit(1)


def _saved_rows(out: str) -> int:
    from omnifault.campaign.results import JOURNAL, Journal, latest_records

    try:
        return len(latest_records(Journal(Path(out) / JOURNAL).read().records))
    except OSError:
        return 0


@app.command("campaign", cls=OneLineUsage)
def campaign_command(
    file: str = typer.Argument(
        ..., metavar="FILE",
        help="Campaign YAML file, or a built-in campaign name (omnifault campaigns)."),
    out: str = typer.Option(..., "--out", "-o", help="Output directory (resumes if it exists)."),
    workers: int | None = typer.Option(
        None, "--workers", "-w", help="Local worker processes (default: one per CPU; 0: here)."
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler",
        help="Run on a Dask cluster: scheduler address tls://HOST:PORT (TLS settings from the "
        "Dask configuration), or tcp://HOST:PORT on a trusted network.",
    ),
    connect_timeout: float | None = typer.Option(
        None, "--connect-timeout", metavar="SECONDS",
        help=f"With a Dask scheduler: give up connecting after this many seconds "
        f"(default {CONNECT_TIMEOUT_S:g}).",
    ),
    dask_local: int | None = typer.Option(
        None, "--dask-local", metavar="N", help="Start a Dask LocalCluster with N worker processes."
    ),
    runs: int | None = typer.Option(None, "--runs", help="Override the file's number of runs."),
    replay_id: str | None = typer.Option(
        None, "--replay", metavar="RUN_ID",
        help="Re-run one row alone: RUN (every controller) or RUN:CONTROLLER.",
    ),
    compare: str | None = typer.Option(
        None, "--compare", metavar="DIR",
        help="With --replay: campaign directory whose row to check against.",
    ),
    mcap: bool = typer.Option(
        False, "--mcap", help="With --replay: also write run.mcap beside the replay's metrics."
    ),
    retry_errors: bool = typer.Option(False, "--retry-errors", help="Re-run rows with errors."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    no_plots: bool = typer.Option(False, "--no-plots", help="No figures."),
    fmt: str = typer.Option("png", "--format", help="Figure format: png, svg or pdf."),
) -> None:
    """Run a Monte Carlo fault-injection campaign (or replay one of its rows)."""
    from omnifault.campaign import CampaignError, load_campaign, run_campaign
    from omnifault.config import ScenarioError

    _check_campaign_options(
        replay_id, compare, fmt, **{"--mcap": mcap, "--workers": workers, "--scheduler": scheduler,
                                    "--dask-local": dask_local, "--retry-errors": retry_errors,
                                    "--connect-timeout": connect_timeout},
    )
    try:
        campaign = load_campaign(file)
        if runs is not None:
            campaign = campaign.with_runs(runs)
        if replay_id is not None:
            if mcap:
                _logs_module()
            _replay(campaign, replay_id, out, compare, figures=not no_plots, fmt=fmt, mcap=mcap)
            return
        with _one_line_warnings():
            outcome = run_campaign(
                campaign, out, workers=workers, scheduler=scheduler, dask_local=dask_local,
                connect_timeout_s=CONNECT_TIMEOUT_S if connect_timeout is None
                else connect_timeout,
                progress=not no_progress, retry_errors=retry_errors, figures=not no_plots,
                fmt=fmt,
            )
    except KeyboardInterrupt:
        typer.secho(
            f"interrupted: {_saved_rows(out)} finished rows are saved in {out}; run the same "
            "command again to resume", fg=typer.colors.YELLOW, err=True,
        )
        raise typer.Exit(130) from None
    except (CampaignError, ScenarioError, ValueError) as err:
        fail(" ".join(str(err).split()))
        return
    s = outcome.summary or {}
    typer.echo(
        f"{campaign.name}: {outcome.new_rows} new rows, {outcome.resumed_rows} resumed, on "
        f"{outcome.executor}, {outcome.wall_time_s:.1f} s; sampled scenarios redrawn "
        f"{s.get('redraws', {}).get('total', 0)} times"
    )
    for line in _campaign_lines(s):
        typer.echo(line)
    typer.echo(f"results: {Path(out) / 'results.parquet'}, report: {Path(out) / 'report.md'}")


@app.command("campaigns")
def campaigns_command() -> None:
    """List the built-in campaign files (run one with: omnifault campaign NAME --out DIR)."""
    from omnifault.campaign import describe_campaigns

    for name, desc in describe_campaigns().items():
        typer.echo(f"{name:24s} {desc}")


@contextlib.contextmanager
def _report_progress(enabled: bool, label: str) -> Iterator[Any]:
    """A spinner and a bar over the report's steps on stderr while it works (``None`` when
    disabled or when stderr is not an interactive terminal)."""
    from rich.console import Console

    console = Console(stderr=True)
    if not enabled or not console.is_interactive:
        yield None
        return
    from rich.markup import escape
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    columns = (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
               MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task(escape(label), total=None)

        def update(step: str, done: int, total: int) -> None:
            bar.update(task, description=escape(f"{label}: {step}"), completed=done, total=total)

        yield update


@app.command("report", cls=OneLineUsage)
def report_command(
    directory: str = typer.Argument(
        ..., metavar="DIR", help="Campaign directory (or a results file)."),
    no_plots: bool = typer.Option(False, "--no-plots", help="No figures."),
    fmt: str = typer.Option("png", "--format", help="Figure format: png, svg or pdf."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress display."),
) -> None:
    """Rebuild a campaign's summary.json, report.md and figures from its results file."""
    from omnifault.campaign import build_report

    if fmt not in FIGURE_FORMATS:
        fail(f"--format must be {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    try:
        with _one_line_warnings(), _report_progress(
            not no_progress, f"report {Path(directory).name}"
        ) as progress:
            summary, files = build_report(directory, figures=not no_plots, fmt=fmt,
                                          progress=progress)
    except (ValueError, OSError) as err:
        fail(" ".join(str(err).split()))
        return
    typer.echo(f"{summary.get('campaign')}: {summary['rows']} rows, {summary['runs']} runs")
    for line in _campaign_lines(summary):
        typer.echo(line)
    for f in files:
        typer.echo(f"wrote {f}")


# --- physics: omnifault validate-mujoco --------------------------------------------------


@app.command(
    "validate-mujoco",
    help="Validate the MuJoCo plant (slip, transients, faults, step cost). Runs "
    "benchmarks/mujoco_validation.py; arguments are passed on (try --help).",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True,
                      "help_option_names": []},  # fmt: skip
    add_help_option=False,
)
def validate_mujoco_cmd(ctx: typer.Context) -> None:
    launch_benchmark("mujoco_validation.py", list(ctx.args))


def main() -> None:
    app()


if __name__ == "__main__":
    main()
