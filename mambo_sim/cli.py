"""The ``mambo-sim`` command line: parse arguments, call the library, map errors to exit codes.

Exit codes (docs/cli.md, per command): 0 success; 1 a run crashed or an expectation failed;
2 bad input (scenario, override, arguments, a recording that would be overwritten, a
controller that cannot be loaded or built); 3 model or internal error; 4 a controller failed
in flight (raised, returned NaN/inf or no Command); 130 interrupted by Ctrl-C; 143 stopped
by SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from mambo_sim.errors import (
    ControllerError,
    MamboSimError,
    ModelError,
    RecordingError,
    ResourceError,
    ScenarioError,
    SweepError,
    Terminated,
    one_line,
)
from mambo_sim.files import check_new_file, write_atomic
from mambo_sim.progress import Progress
from mambo_sim.report import (  # format_summary, format_comparison: importable from here too
    fmt_value,
    format_comparison,
    format_summary,
    junit_xml,
)
from mambo_sim.signals import SIGNALS

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERNAL, EXIT_CONTROLLER = 0, 1, 2, 3, 4
EXIT_SIGINT, EXIT_SIGTERM = 130, 143
SCENARIO_HELP = "scenario YAML file, or the name of a shipped one (mambo-sim scenarios)"


class _Parser(argparse.ArgumentParser):
    """argparse that exits with code 2 and one line, as everywhere else."""

    def error(self, message: str):  # type: ignore[override]
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions wrapped to the terminal; examples (the epilog) kept as written."""

    def _fill_text(self, text, width, indent):
        if text.startswith("example"):
            return super()._fill_text(text, width, indent)
        return "\n\n".join(
            textwrap.fill(par, width, initial_indent=indent, subsequent_indent=indent)
            for par in text.split("\n\n")
        )


def _load(path: str, overrides: Sequence[str], controller: str | None = None):
    from mambo_sim.scenario.spec import load_scenario

    return load_scenario(path, overrides=overrides, controller=controller)


def _controller_arg(name: str | None, *, flag: str = "--controller") -> str | None:
    """A built-in name or a plug-in type that imports and is a controller (exit 2 if not)."""
    if name is not None:
        from mambo_sim.run.controllers import load_factory

        load_factory(name, where=flag)
    return name


#: Flags that contradict each other: (command, flag attribute, flag, other attribute, other).
_CONFLICTS = (
    ("output", "-o/--output", "no_record", "--no-record"),
    ("overwrite", "--overwrite", "no_record", "--no-record"),
    ("live", "--live", "serve", "--serve"),
)


def _conflict(args) -> str | None:
    """The first pair of given flags that contradict each other, as a message, or None."""
    for a, flag_a, b, flag_b in _CONFLICTS:
        if a == "overwrite" and (
            getattr(args, "video", None) or getattr(args, "summary_json", None)
        ):
            continue  # --overwrite then applies to the video or the --summary-json file
        if getattr(args, a, None) and getattr(args, b, None):
            return f"{flag_a} and {flag_b} contradict each other; give one"
    return None


# --- commands ------------------------------------------------------------------------------


def cmd_run(args) -> int:
    from mambo_sim.run.simulate import simulate

    # --controller X flies X as the scenario's controller.type: controller.params (--set)
    # are checked against X, its expectations are expect.X
    scenario = _load(args.scenario, args.set, _controller_arg(args.controller))
    controller = scenario.controller.type
    _check_design_settings(args.set, [controller])
    if args.seeds:
        return _run_ensemble(args, scenario, controller)
    out = None
    if not args.no_record:
        from mambo_sim import recording

        out = (
            Path(args.output) if args.output else recording.default_path(scenario.name, controller)
        )
        recording.check_writable(out, overwrite=args.overwrite)
    if args.video:
        from mambo_sim.recording.video import check_video_path

        check_video_path(Path(args.video), overwrite=args.overwrite)
    summary_json = _summary_json_path(args, out)
    where = _check_memory([scenario], args.scenario, record=out is not None, args=args)
    live = _live_stream(args, scenario, controller)
    try:
        progress = Progress(f"{scenario.name} {controller}", quiet=args.quiet)
        try:
            result, fault = _fly(
                simulate, scenario, controller=controller, progress=progress, live=live, **where
            )
        finally:
            progress.close()
        if live is not None and live.error is not None:
            print(f"mambo-sim: warning: {live.error}; the run went on", file=sys.stderr)
        # A signal now waits for the recording, the summary and --summary-json (docs/cli.md
        # promises both); a recording that cannot be written does not cost the other two.
        failed = None
        with SIGNALS.hold():
            if out is not None:
                from mambo_sim import recording

                try:
                    out = recording.write_recording(
                        out, [result], overwrite=args.overwrite, unique=not args.output
                    )
                except RecordingError as exc:
                    failed = exc
            print(format_summary(result), flush=True)
            if out is not None and failed is None:
                print(f"recording: {out}  (open with: rerun {out})")
            if summary_json is not None:
                _write_json(summary_json, result.summary.to_json(), overwrite=args.overwrite)
        if failed is not None:
            raise failed
        if args.video:
            from mambo_sim.recording.video import flight_of_result

            _write_video(flight_of_result(result), Path(args.video), args)
        if live is not None and live.served is not None and not result.summary.interrupted:
            _serve_until_interrupted(live)
    finally:
        if live is not None:
            live.close()
    return _run_code([result], [fault])


def _fly(simulate, scenario: Scenario, **kw):
    """``(result, None)``, or for a controller that failed in flight ``(its flight so far,
    the ControllerError)``: the caller summarises and records it like any run, then
    reports the error (``_report_faults``)."""
    try:
        return simulate(scenario, **kw), None
    except ControllerError as exc:
        if exc.result is None:  # set-up: nothing flew
            raise
        return exc.result, exc


def _report_faults(faults) -> bool:
    """One stderr line per controller that failed in flight (``--traceback``: and where);
    True if there was one."""
    faults = [f for f in faults if f is not None]
    for f in faults:
        hint = "" if _TRACEBACK[0] or f.cause is None else " (--traceback shows where)"
        print(f"mambo-sim: controller error: {f}{hint}", file=sys.stderr)
        if _TRACEBACK[0] and f.cause is not None:
            import traceback

            print("".join(traceback.format_exception(f.cause)).rstrip(), file=sys.stderr)
    return bool(faults)


#: ``--traceback`` given (set once the arguments are parsed).
_TRACEBACK = [False]


def _check_design_settings(sets: Sequence[str], designs: Sequence[str]) -> None:
    """Refuse a ``--set`` that none of ``designs`` reads (``check_design_settings``)."""
    from mambo_sim.scenario.spec import check_design_settings

    check_design_settings([a.split("=", 1)[0].strip() for a in sets], designs, where="--set")


def _run_ensemble(args, scenario: Scenario, controller: str) -> int:
    """``run --seeds``: one design over the seeds; its table; exit 1 if an expectation
    failed (the ensemble block's, or a per-flight one on some seed)."""
    from mambo_sim.campaigns import ensemble_cli
    from mambo_sim.campaigns.ensemble import parse_seeds

    seeds = parse_seeds(args.seeds)
    ensemble_cli.check_no_recording(args)
    if args.live or args.serve:
        raise RecordingError("--seeds flies an ensemble in worker processes: no --live/--serve")
    summary_json = _summary_json_path(args, None)
    ens = ensemble_cli.fly(args.scenario, seeds, controller, args, f"{scenario.name} {controller}")
    results = ensemble_cli.expectations_of(scenario, controller, ens)
    print(ensemble_cli.format_ensemble(ens, results))
    if summary_json is not None:
        data = dict(ens.to_json(), expectations=[r.to_json() for r in results])
        _write_json(summary_json, data, overwrite=args.overwrite)
    return ensemble_cli.exit_code([ens], results)


def _compare_ensemble(args, scenario: Scenario, names: list[str]) -> int:
    """``compare --seeds``: every design on the same seeds, side by side, with paired tests
    of each design against the first."""
    from mambo_sim.campaigns import ensemble_cli
    from mambo_sim.campaigns.ensemble import parse_seeds

    seeds = parse_seeds(args.seeds)
    ensemble_cli.check_no_recording(args)
    summary_json = _summary_json_path(args, None)
    ens = [ensemble_cli.fly(args.scenario, seeds, c, args, f"{scenario.name} {c}") for c in names]
    paired = {e.controller: ensemble_cli.paired_tests(ens[0], e) for e in ens[1:]}
    results = {e.controller: ensemble_cli.expectations_of(scenario, e.controller, e) for e in ens}
    print(ensemble_cli.format_comparison(ens, paired))
    for rs in results.values():
        for e in rs:
            print(
                f"  {'PASS' if e.passed else 'FAIL'} {e.controller}: {e.name} "
                f"({e.detail}{ensemble_cli.value_text(e)})"
            )
    if summary_json is not None:
        _write_json(
            summary_json,
            ensemble_cli.comparison_json(ens, paired, results),
            overwrite=args.overwrite,
        )
    return ensemble_cli.exit_code(ens, [e for rs in results.values() for e in rs])


def _live_stream(args, scenario: Scenario, controller: str):
    """The LiveStream that --live / --serve ask for, or None."""
    if not (args.live or args.serve):
        return None
    from mambo_sim.recording import live

    opts = {"rate_hz": args.live_rate}
    if args.serve:
        stream = live.LiveStream(
            scenario,
            controller,
            serve=True,
            grpc_port=args.grpc_port,
            web_port=args.web_port,
            **opts,
        )
        served = stream.served
        assert served is not None  # serve=True serves
        print(f"live: web viewer at {served.web_url} (gRPC {served.grpc_url})", flush=True)
        return stream
    if args.live == _SPAWN:
        if not live.has_display():
            raise RecordingError(
                "--live: no display here (DISPLAY and WAYLAND_DISPLAY are "
                "unset) for a native viewer; use --serve for the web viewer, "
                "or --live URL of a viewer elsewhere"
            )
        stream = live.LiveStream(scenario, controller, spawn=True, **opts)
        print("live: streaming to a new rerun viewer", flush=True)
        return stream
    if not args.live.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        raise RecordingError(
            f"--live: expected a viewer URL like "
            f"rerun+http://127.0.0.1:9876/proxy, got {args.live!r}"
        )
    stream = live.LiveStream(scenario, controller, connect=args.live, **opts)
    print(f"live: streaming to {args.live}", flush=True)
    return stream


def _serve_until_interrupted(live) -> None:
    """After the run, --serve keeps the web viewer up until Ctrl-C."""
    import time

    print(f"live: the run is over; still serving at {live.served.web_url} until Ctrl-C", flush=True)
    try:
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        SIGNALS.first = None  # this Ctrl-C ends the serving, not the run (docs/cli.md)
        print("live: stopped serving", flush=True)


_SPAWN = "spawn"


def _run_code(results, faults=()) -> int:
    """``run``/``compare``: 130/143 interrupted; 4 a controller failed in flight; 1 a run
    crashed or an expectation failed."""
    faulty = _report_faults(faults)
    if any(r.summary.interrupted for r in results) or SIGNALS.first is not None:
        return SIGNALS.code
    if faulty:
        return EXIT_CONTROLLER
    if any(r.summary.crashed or not r.summary.passed for r in results):
        return EXIT_FAILED
    return EXIT_OK


def _check_memory(
    scenarios, source: str, *, record: bool = False, together: bool = False, args=None
) -> dict:
    """Refuse runs that fit neither in memory nor with their traces on disk; the keywords
    ``simulate`` takes for where the traces go (one stderr line when that is on disk)."""
    from mambo_sim.run.memory import check_runs

    asked = bool(getattr(args, "trace_on_disk", False))
    placement = check_runs(
        scenarios, source=source, record=record, together=together, on_disk=True if asked else None
    )
    if placement.on_disk:
        print(f"mambo-sim: {placement.describe()}", file=sys.stderr, flush=True)
    return {"trace_on_disk": placement.on_disk, "trace_dir": placement.directory}


def _summary_json_path(args, recording: Path | None) -> Path | None:
    """``--summary-json``, checked before the run as a recording path is (files.py)."""
    if not args.summary_json:
        return None
    path = Path(args.summary_json)
    if recording is not None and path.absolute() == recording.absolute():
        raise RecordingError(f"{path}: --summary-json names the recording's own file")
    check_new_file(path, overwrite=args.overwrite)
    return path


def _write_json(path: Path, data, *, overwrite: bool) -> None:
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"  # to_json has no NaN left
    with SIGNALS.hold():
        write_atomic(path, text, overwrite=overwrite)


def cmd_check(args) -> int:
    from mambo_sim.run.simulate import simulate

    scenarios = [(p, _load(p, args.set)) for p in args.scenarios]  # validate all first
    _check_design_settings(args.set, [c for _, sc in scenarios for c in sc.expect])
    where = {p: _check_memory([sc], p, args=args) for p, sc in scenarios}
    junit = Path(args.junit) if args.junit else None
    if junit is not None:
        check_new_file(junit, overwrite=args.overwrite)
    failed = 0
    cases = []
    errored: list = []  # (file, scenario name, controller, message, wall) of failed controllers
    faults: list = []
    from mambo_sim.campaigns import ensemble_cli

    # A scenario with an ensemble: section (or every one, with --seeds) is checked over its
    # seeds: each controller of either expect block once per seed (docs/scenarios.md).
    seeds = {p: _check_seeds(args, sc) for p, sc in scenarios}
    total_steps = sum(sc.n_steps * len(sc.expect) for p, sc in scenarios if seeds[p] is None)
    progress = Progress("check", quiet=args.quiet)
    offset = 0

    def step_progress(done: int, total: int) -> None:
        progress(offset + done, total_steps)

    todo = [(path, sc, c) for path, sc in scenarios for c in _check_controllers(sc, seeds[path])]
    for path, scenario in scenarios:
        if not _check_controllers(scenario, seeds[path]):
            print(f"{path}: no expect block; nothing to check")
    done = 0
    interrupted = None  # the (path, scenario, controller) a signal stopped
    try:
        for path, scenario, controller in todo:
            interrupted = (path, scenario, controller)
            path_seeds = seeds[path]
            if path_seeds is not None:
                ens = ensemble_cli.fly(
                    path, path_seeds, controller, args, f"{scenario.name} {controller}"
                )
                interrupted = None
                done += 1
                for e in ensemble_cli.expectations_of(scenario, controller, ens):
                    failed += not e.passed
                    print(
                        f"{'PASS' if e.passed else 'FAIL'} {path} {controller}: {e.name} "
                        f"({e.detail}{ensemble_cli.value_text(e)})"
                    )
                    cases.append((path, scenario.name, controller, e, ens.wall_s))
                print(
                    f"     {path} {controller}: {ens.n_seeds} seeds, crashed "
                    f"{ens.crash_rate}, failed {ens.failure_rate}"
                )
                continue
            try:
                result, fault = _fly(
                    simulate, scenario, controller=controller, progress=step_progress, **where[path]
                )
            except ControllerError as exc:  # its constructor raised: nothing flew
                result, fault = None, exc
            finally:
                offset += scenario.n_steps
            if result is not None and result.summary.interrupted:
                break  # its expectations are not results: not one of them is reported
            interrupted = None
            done += 1
            if fault is not None:  # an error testcase; its partial flight's values are not
                faults.append(fault)  # results; the other runs and files go on
                print(f"ERROR {path} {controller}: {fault}")
                errored.append(
                    (
                        path,
                        scenario.name,
                        controller,
                        str(fault),
                        0.0 if result is None else result.summary.wall_time_s,
                    )
                )
                continue
            for e in result.summary.expectations:
                status = "PASS" if e.passed else "FAIL"
                failed += not e.passed
                measured = fmt_value(e.value, e.limit)
                print(f"{status} {path} {controller}: {e.name} (measured {measured})")
                cases.append((path, scenario.name, controller, e, result.summary.wall_time_s))
            if result.summary.crashed:
                print(
                    f"     {path} {controller}: crashed at t = {result.summary.crash_time_s:.3f}"
                    f" s: {result.summary.crash_reason}"
                )
    except (KeyboardInterrupt, Terminated):  # outside a run's loop (set-up, printing)
        if interrupted is None:
            interrupted = todo[min(done, len(todo) - 1)]
    finally:
        progress.close()
    total = len(cases)
    if interrupted is not None:
        path, scenario, controller = interrupted
        print(
            f"INTERRUPTED at {path} {controller}: {total - failed} passed, {failed} failed, "
            f"{len(todo) - done} run(s) not checked"
        )
    else:
        errors = f", {len(errored)} controller error(s)" if errored else ""
        print(f"{total - failed} passed, {failed} failed{errors}")
    if junit is not None:
        stopped = (todo[done:] or [interrupted]) if interrupted is not None else []
        with SIGNALS.hold():
            xml = junit_xml(cases, stopped, errored, signal_name=_signal_name())
            write_atomic(junit, xml, overwrite=args.overwrite)
    _report_faults(faults)
    if interrupted is not None:
        return SIGNALS.code
    if faults:
        return EXIT_CONTROLLER
    return EXIT_FAILED if failed else EXIT_OK


def _check_seeds(args, scenario: Scenario) -> tuple[int, ...] | None:
    """The seeds ``check`` flies a scenario on: ``--seeds``, else its ``ensemble.seeds``;
    None: one flight (no ensemble)."""
    from mambo_sim.campaigns.ensemble import parse_seeds

    if args.seeds:
        return parse_seeds(args.seeds)
    if scenario.ensemble is not None:
        return parse_seeds(scenario.ensemble.seeds, option=f"{scenario.name}: ensemble.seeds")
    return None


def _check_controllers(scenario: Scenario, seeds) -> list[str]:
    """The controllers ``check`` flies: the expect block's, and in an ensemble its block's."""
    names = list(scenario.expect)
    if seeds is not None and scenario.ensemble is not None:
        names += [c for c in scenario.ensemble.expect if c not in names]
    return names


def _signal_name() -> str:
    return "SIGTERM" if SIGNALS.code == EXIT_SIGTERM else "SIGINT"


def cmd_compare(args) -> int:
    from mambo_sim.run.simulate import simulate

    scenario = _load(args.scenario, args.set)
    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not names:
        raise ScenarioError(
            "expected a comma-separated list of controller names", file="--controllers"
        )
    for c in names:
        _controller_arg(c, flag="--controllers")
    _check_design_settings(args.set, names)
    if args.seeds:
        return _compare_ensemble(args, scenario, names)
    out = None
    if not args.no_record:
        from mambo_sim import recording

        out = Path(args.output) if args.output else recording.default_path(scenario.name, "compare")
        recording.check_writable(out, overwrite=args.overwrite)
    summary_json = _summary_json_path(args, out)
    where = _check_memory(
        [scenario] * len(names), args.scenario, record=out is not None, together=True, args=args
    )
    results, faults = [], []
    try:
        for c in names:
            progress = Progress(f"{scenario.name} {c}", quiet=args.quiet)
            try:  # a controller that fails in flight: its flight so far, and the next one
                result, fault = _fly(simulate, scenario, controller=c, progress=progress, **where)
            finally:
                progress.close()
            results.append(result)
            faults.append(fault)
            if results[-1].summary.interrupted:
                break
    except (KeyboardInterrupt, Terminated):  # between two runs: keep the runs so far
        if not results:
            raise
    print(format_comparison(results))
    if out is not None:
        from mambo_sim import recording

        with SIGNALS.hold():
            out = recording.write_recording(
                out, results, overwrite=args.overwrite, unique=not args.output
            )
        print(f"recording: {out}  (open with: rerun {out})")
    if summary_json is not None:
        _write_json(summary_json, [r.summary.to_json() for r in results], overwrite=args.overwrite)
    return _run_code(results, faults)


def cmd_scenarios(args) -> int:
    from mambo_sim.resources import scenarios_dir, shipped_scenarios
    from mambo_sim.scenario.spec import load_scenario

    shipped = shipped_scenarios()
    print(
        f"{len(shipped)} shipped scenarios in {scenarios_dir()} "
        "(run one by name: mambo-sim run NAME):"
    )
    w = max((len(n) for n in shipped), default=4)
    for name, path in shipped.items():
        sc = load_scenario(path)
        desc = " ".join(sc.description.split()) or "(no description)"
        if args.full:
            body = textwrap.fill(
                desc, 96, initial_indent=" " * (w + 13), subsequent_indent=" " * (w + 13)
            ).lstrip()
        else:
            body = desc if len(desc) <= 72 else desc[:69].rstrip() + "..."
        print(f"  {name:<{w}}  {sc.duration_s:5g} s  {body}")
    return EXIT_OK


def cmd_schema(args) -> int:
    from mambo_sim.scenario.spec import scenario_field_table, scenario_schema

    if args.markdown:
        print(scenario_field_table())
    else:
        print(json.dumps(scenario_schema(), indent=2))
    return EXIT_OK


def cmd_inspect(args) -> int:
    from mambo_sim import recording

    print(recording.inspect_recording(Path(args.recording)).format())
    return EXIT_OK


def cmd_plot(args) -> int:
    from mambo_sim.recording import plots as plotting

    out = plotting.plot_recording(Path(args.recording), Path(args.output), overwrite=args.overwrite)
    print(f"figure: {out}")
    return EXIT_OK


def cmd_export(args) -> int:
    from mambo_sim.recording import tables

    tables.export_paths(Path(args.output), ["run"])  # the suffix, before reading anything
    found = tables.recording_tables(Path(args.recording))
    for path in tables.write_tables(found, Path(args.output), overwrite=args.overwrite):
        print(f"wrote {path}")
    t0 = next(iter(found.values()))
    print(
        f"{len(found)} run(s) ({', '.join(found)}), {t0.num_rows} rows and "
        f"{t0.num_columns} columns each: {TIME_COLUMN_HELP}"
    )
    return EXIT_OK


TIME_COLUMN_HELP = "sim_time (s), then <entity>/<series> in the recording's units"


def _size_arg(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT, e.g. 480x360, got {text!r}"
        ) from None
    return w, h


def _write_video(flight, out: Path, args) -> None:
    from mambo_sim.recording import video

    progress = Progress(f"video {out.name}", unit="frames", quiet=args.quiet)
    try:
        n = video.write_video(
            flight,
            out,
            fps=args.fps,
            size=args.size,
            speed=args.speed,
            overwrite=args.overwrite,
            progress=progress,
        )
    finally:
        progress.close()
    print(f"video: {out} ({n} frames at {args.fps} fps; down and chase cameras)")


def cmd_video(args) -> int:
    from mambo_sim.recording import video

    out = Path(args.output)
    video.check_video_path(out, overwrite=args.overwrite)
    _write_video(video.flight_of_recording(Path(args.recording), run=args.run), out, args)
    return EXIT_OK


def cmd_sweep(args) -> int:
    from mambo_sim.campaigns import sweep

    return sweep.main(args)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mambo-sim")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed)"


# --- parser --------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    fmt = _Formatter
    p = _Parser(
        prog="mambo-sim",
        description="MuJoCo testbed for the bounded UDE control of a SLAM-equipped Parrot Mambo.",
        epilog="example:\n  mambo-sim run scenarios/three_waypoint.yaml",
        formatter_class=fmt,
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    traceback_help = (
        "after an error's one line, also print its Python traceback (a "
        "controller that failed: the traceback of its own exception)"
    )
    p.add_argument("--traceback", action="store_true", help=traceback_help)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def add_set(sp):
        sp.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="PATH=VALUE",
            help="override a scenario field, validated like the file "
            "(repeatable), e.g. controller.bounds.roll_deg=8",
        )

    def add_quiet(sp):
        sp.add_argument(
            "-q",
            "--quiet",
            action="store_true",
            help="no progress on stderr (shown as a bar on a terminal, otherwise "
            "as a line every few seconds)",
        )

    def add_video_options(sp):
        sp.add_argument("--fps", type=int, default=30, help="frames per second (default 30)")
        sp.add_argument(
            "--size",
            type=_size_arg,
            default=(480, 360),
            metavar="WxH",
            help="size of each of the two views in px (default 480x360)",
        )
        sp.add_argument(
            "--speed",
            type=float,
            default=1.0,
            help="simulated seconds per video second (default 1: real time)",
        )

    def add_trace(sp):
        sp.add_argument(
            "--trace-on-disk",
            action="store_true",
            help="keep the run's trace in files on disk, not in memory (in "
            "MAMBO_SIM_TRACE_DIR, default the temporary directory; done "
            "anyway when only that fits: docs/performance.md, Memory)",
        )

    def add_seeds(sp):
        g = sp.add_argument_group("seed ensembles (docs/cli.md, Ensembles)")
        g.add_argument(
            "--seeds",
            metavar="N|A-B",
            help="fly every seed of N (0..N-1) or A-B (inclusive) in parallel and "
            "judge the distribution: rates with 95 %% Wilson intervals, "
            "quantiles; no recording"
            + (
                " (default for check: the scenario's ensemble.seeds)"
                if sp.prog.endswith("check")
                else ""
            ),
        )
        g.add_argument(
            "--workers", type=int, default=None, help="flights at a time (default: the cores)"
        )
        g.add_argument(
            "--executor",
            choices=("process", "ray"),
            default="process",
            help="process (default): worker processes here; ray: Ray tasks",
        )
        g.add_argument(
            "--address",
            default=None,
            metavar="HOST:PORT",
            help="--executor ray: the cluster's head (default: Ray started here)",
        )

    def add_record(sp):
        sp.add_argument(
            "-o",
            "--output",
            metavar="OUT.rrd",
            help="recording path (default: runs/<scenario>-<controller>-<UTC>.rrd)",
        )
        sp.add_argument("--no-record", action="store_true", help="write no recording")
        sp.add_argument(
            "--overwrite",
            action="store_true",
            help="replace an existing recording (and --summary-json file)",
        )
        sp.add_argument("--summary-json", metavar="FILE", help="write the summary as JSON")

    r = sub.add_parser(
        "run",
        help="fly one scenario and print what happened",
        formatter_class=fmt,
        description="Fly one scenario with one controller; print a summary; write a recording.",
        epilog="examples:\n  mambo-sim run scenarios/three_waypoint.yaml\n"
        "  mambo-sim run three_waypoint --serve      # watch it in a browser\n"
        "  mambo-sim run scenarios/three_waypoint.yaml --controller ude "
        "--set controller.bounds.roll_deg=8 -o ude.rrd",
    )
    r.add_argument("scenario", help=SCENARIO_HELP)
    r.add_argument(
        "--controller",
        help="bounded_ude, ude, saturated_ude, pid, or a plug-in "
        "package.module:ClassName (default: the file's controller.type)",
    )
    add_set(r)
    add_record(r)
    r.add_argument(
        "--video",
        metavar="FILE.mp4",
        help="also write a video of the flight (see mambo-sim video --help)",
    )
    add_video_options(r)
    lv = r.add_argument_group("live view (the .rrd written after the run stays lossless)")
    lv.add_argument(
        "--live",
        nargs="?",
        const=_SPAWN,
        metavar="URL",
        help="stream the flight to a rerun viewer while it flies: a new native "
        "viewer (needs a display), or the viewer / proxy at URL, e.g. "
        "rerun+http://127.0.0.1:9876/proxy",
    )
    lv.add_argument(
        "--serve",
        action="store_true",
        help="no display: serve rerun's web viewer, print its address, stream "
        "the flight to it, keep serving after the run until Ctrl-C",
    )
    lv.add_argument(
        "--live-rate",
        type=float,
        default=100.0,
        metavar="HZ",
        help="rows per simulated second sent to the viewer (default 100)",
    )
    lv.add_argument("--web-port", type=int, default=9090, help="--serve: HTTP port (9090)")
    lv.add_argument("--grpc-port", type=int, default=9876, help="--serve: gRPC port (9876)")
    add_quiet(r)
    add_trace(r)
    add_seeds(r)
    r.set_defaults(func=cmd_run)

    c = sub.add_parser(
        "check",
        help="run every expectation of scenario files; exit 1 if any fails",
        formatter_class=fmt,
        description="Run each scenario for every controller its expect block names and check "
        "each expectation.",
        epilog="example:\n  mambo-sim check scenarios/*.yaml --junit check.xml",
    )
    c.add_argument("scenarios", nargs="+", help="scenario YAML files or shipped scenario names")
    c.add_argument("--junit", metavar="FILE", help="also write JUnit XML")
    c.add_argument("--overwrite", action="store_true", help="replace an existing --junit file")
    add_set(c)
    add_quiet(c)
    add_trace(c)
    add_seeds(c)
    c.set_defaults(func=cmd_check)

    k = sub.add_parser(
        "compare",
        help="the same scenario under several controllers, side by side",
        formatter_class=fmt,
        description="Fly one scenario under each controller; print one table; write all "
        "runs into one recording (/<controller>/...).",
        epilog="example:\n  mambo-sim compare scenarios/three_waypoint.yaml "
        "--controllers bounded_ude,ude,saturated_ude",
    )
    k.add_argument("scenario", help=SCENARIO_HELP)
    k.add_argument(
        "--controllers",
        default="bounded_ude,ude,saturated_ude",
        help="comma-separated controller names (default: all three)",
    )
    add_set(k)
    add_record(k)
    add_quiet(k)
    add_trace(k)
    add_seeds(k)
    k.set_defaults(func=cmd_compare)

    sc = sub.add_parser(
        "scenarios",
        help="list the shipped scenarios with their descriptions",
        formatter_class=fmt,
        description="List the scenarios installed with mambo-sim: the name that run, compare, "
        "check and sweep accept in place of a file, the flight's duration and its "
        "description.",
        epilog="examples:\n  mambo-sim scenarios\n  mambo-sim run three_waypoint",
    )
    sc.add_argument("--full", action="store_true", help="whole descriptions, not one line")
    sc.set_defaults(func=cmd_scenarios)

    s = sub.add_parser(
        "schema",
        help="print the JSON Schema of scenario files",
        formatter_class=fmt,
        description="Print the scenario format as JSON Schema (draft 2020-12), for editors "
        "and validators; --markdown prints the field table of docs/scenarios.md.",
        epilog="examples:\n  mambo-sim schema > scenario.schema.json\n"
        "  mambo-sim schema --markdown",
    )
    s.add_argument(
        "--markdown",
        action="store_true",
        help="print the field reference table of docs/scenarios.md instead",
    )
    s.set_defaults(func=cmd_schema)

    i = sub.add_parser(
        "inspect",
        help="list a recording's entities, series statistics and summary",
        formatter_class=fmt,
        description="Read a recording back and list its entities (with row counts), the "
        "statistics of every scalar series (unit, count, min, max, final) and the "
        "summary of each run it holds.",
        epilog="example:\n  mambo-sim inspect runs/three_waypoint.rrd",
    )
    i.add_argument("recording", help=".rrd file")
    i.set_defaults(func=cmd_inspect)

    pl = sub.add_parser(
        "plot",
        help="static figures like the paper's Fig. 5 and Fig. 6 from a recording",
        formatter_class=fmt,
        description="Draw roll and pitch against their bounds (Fig. 5) and x, y, z and the "
        "path (Fig. 6) of every run in a recording into one PNG (needs the "
        "plot extra: matplotlib).",
        epilog="example:\n  mambo-sim plot runs/three_waypoint.rrd -o fig.png",
    )
    pl.add_argument("recording", help=".rrd file")
    pl.add_argument("-o", "--output", required=True, metavar="FIG.png", help="PNG to write")
    pl.add_argument("--overwrite", action="store_true", help="replace an existing figure")
    pl.set_defaults(func=cmd_plot)

    ex = sub.add_parser(
        "export",
        help="a recording's time series as CSV, Parquet or NPZ tables",
        formatter_class=fmt,
        description="Write every scalar series of a recording as named columns, one row per "
        "physics step: sim_time (s), then <entity>/<series> (e.g. "
        "attitude/roll/phi) in the recording's units (CSV: in each header, "
        "'name [unit]'; Parquet: each field's metadata; NPZ: the key 'units'). "
        "A comparison gives one table per run: FILE-<controller>.csv / .parquet, "
        "or <controller>/<column> keys in one .npz.",
        epilog="examples:\n  mambo-sim export runs/three_waypoint.rrd -o trace.csv\n"
        "  mambo-sim export compare.rrd -o trace.parquet",
    )
    ex.add_argument("recording", help=".rrd file")
    ex.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="FILE",
        help="trace.csv, trace.parquet or trace.npz (the suffix picks the format)",
    )
    ex.add_argument("--overwrite", action="store_true", help="replace existing files")
    ex.set_defaults(func=cmd_export)

    v = sub.add_parser(
        "video",
        help="an MP4 of a recorded flight: down and chase cameras side by side",
        formatter_class=fmt,
        description="Render the vehicle's down camera and a chase camera side by side with "
        "MuJoCo offscreen (EGL or OSMesa, no display needed) from the recorded "
        "pose, with the time, the tilt, roll and pitch as bars against the bound, "
        "and encode H.264 with PyAV (extra: video). A comparison: --run picks "
        "the controller.",
        epilog="examples:\n  mambo-sim video runs/three_waypoint.rrd -o flight.mp4\n"
        "  mambo-sim video compare.rrd --run ude -o ude.mp4 --speed 2",
    )
    v.add_argument("recording", help=".rrd file")
    v.add_argument("-o", "--output", required=True, metavar="FILE.mp4", help="video to write")
    v.add_argument(
        "--run", metavar="CONTROLLER", help="the run of a comparison to show (default: the first)"
    )
    add_video_options(v)
    v.add_argument("--overwrite", action="store_true", help="replace an existing video")
    add_quiet(v)
    v.set_defaults(func=cmd_video)

    sw = sub.add_parser(
        "sweep",
        help="Monte Carlo / grid campaign over scenario fields",
        formatter_class=fmt,
        description="Fly every combination of the --grid values, each with N seeded random "
        "draws of the --random fields, in parallel; write runs.csv (one row a "
        "run), summary.json (pass rate of each expectation, worst cases) and the "
        "recording of the worst run of each failing expectation into DIR.",
        epilog="example:\n  mambo-sim sweep scenarios/three_waypoint.yaml "
        "--random plant.payload_kg='uniform(0,0.02)' --n 100 -o sweeps/payload",
    )
    sw.add_argument("scenario", help=SCENARIO_HELP)
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="PATH=v1,v2,...",
        help="a scenario field and the values it takes, comma-separated "
        "(repeatable: every combination is flown), e.g. "
        "controller.bounds.roll_deg=8,10,12",
    )
    sw.add_argument(
        "--random",
        action="append",
        default=[],
        metavar="PATH=normal(mu,sigma)",
        help="normal(mu,sigma) or uniform(lo,hi)",
    )
    sw.add_argument("--n", type=int, default=None, help="number of random variants")
    sw.add_argument("--workers", type=int, default=None, help="worker processes (default: cores)")
    sw.add_argument(
        "--executor",
        choices=("auto", "batch", "process", "ray"),
        default="auto",
        help="process: one variant at a time per worker, on the compiled loop "
        "where it can fly (the fastest); batch: many variants per worker in "
        "one mujoco.batch.Batch; ray: one variant per task on a Ray cluster "
        "(--address; the 'ray' extra); auto (default): process",
    )
    sw.add_argument(
        "--address",
        default=None,
        metavar="HOST:PORT",
        help="--executor ray: the cluster's head (ray start --head prints it); "
        "default: Ray started on this machine for the campaign",
    )
    sw.add_argument(
        "--batch-size",
        type=int,
        default=None,
        metavar="N",
        help="variants per Batch (default 128; each holds ~0.44 kB a physics step "
        "until its batch is summarised)",
    )
    sw.add_argument("--seed", type=int, default=0, help="seed of the random draws")
    sw.add_argument("--controller", help="controller (default: the file's)")
    sw.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    sw.add_argument("--overwrite", action="store_true", help="reuse a non-empty output folder")
    add_set(sw)
    add_quiet(sw)
    sw.set_defaults(func=cmd_sweep)
    for command in sub.choices.values():  # before or after the command's name
        command.add_argument(
            "--traceback", action="store_true", default=argparse.SUPPRESS, help=traceback_help
        )
    return p


def _warnings_as_lines() -> None:
    """mambo-sim's own warnings (e.g. YawMapWarning) as one stderr line each."""
    import warnings

    from mambo_sim.errors import MamboSimWarning

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, MamboSimWarning):
            print(f"mambo-sim: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show


def main(argv: Sequence[str] | None = None) -> int:
    # rerun's own log lines (its file writer's "No space left on device", ...) are not ours
    # to print: its failures reach the user as one RecordingError line.  RUST_LOG=warn (or
    # any level) set by the user shows them again.
    os.environ.setdefault("RUST_LOG", "off")
    with SIGNALS.installed():
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    _warnings_as_lines()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        _TRACEBACK[0] = bool(getattr(args, "traceback", False))
        conflict = _conflict(args)
        if conflict:
            print(f"mambo-sim {args.command}: error: {conflict}", file=sys.stderr)
            return EXIT_USAGE
        return args.func(args)
    except (KeyboardInterrupt, Terminated):
        print("mambo-sim: interrupted", file=sys.stderr)
        return SIGNALS.code
    except Exception as exc:
        return _error_code(exc)


def _error_code(exc: Exception) -> int:
    """The message (one line) and exit code of an exception; after a signal, the signal's."""
    if SIGNALS.first is not None:  # whatever a signal broke is the signal's doing
        print("mambo-sim: interrupted", file=sys.stderr)
        return SIGNALS.code
    if isinstance(exc, BrokenPipeError):
        return EXIT_OK
    original = exc
    if isinstance(exc, ControllerError) and exc.t_s is not None:  # in flight, nothing kept
        kind, code = "controller error", EXIT_CONTROLLER
    elif isinstance(
        exc, (ScenarioError, SweepError, RecordingError, ResourceError, ControllerError)
    ):
        kind, code = "error", EXIT_USAGE
    elif isinstance(exc, ModelError):
        kind, code = "model error", EXIT_INTERNAL
    elif isinstance(exc, MamboSimError):
        kind, code = "error", EXIT_INTERNAL
    else:
        kind, code = "internal error", EXIT_INTERNAL
    text = f"{type(exc).__name__}: {exc}" if kind == "internal error" else str(exc)
    print(f"mambo-sim: {kind}: {one_line(text)}", file=sys.stderr)
    if _TRACEBACK[0]:
        import traceback

        cause = getattr(original, "cause", None) or original
        print("".join(traceback.format_exception(cause)).rstrip(), file=sys.stderr)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
