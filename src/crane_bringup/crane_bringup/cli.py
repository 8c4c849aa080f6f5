"""The command line behind ``./crane``: ``demo``, ``simulate``, ``reproduce``, ``bench``, ``tune``.

Configuration comes from ``config/crane.yaml`` of the repository (``CRANE_CONFIG_DIR``, which
``./crane`` sets), scenario files in ``config/scenarios/`` and ``--set section.key=value``.
"""

import argparse
import csv
import json
import os
from pathlib import Path
import shutil
import signal
import sys

from crane_bringup.destinations import check_writable, Destination
from crane_bringup.faults import FAULT_NAMES
from crane_core.config import ConfigError, CraneConfig, load_config
from crane_core.controller import InfeasibleTaskError
from crane_core.metrics import compute_metrics
from crane_core.registry import CONTROLLER_NAMES, start_controller
from crane_core.simulation import simulate, Trajectory


PAPER_SENSING = 'sensing.ideal=true'   # the paper gives its controllers the true state


def config_dir() -> Path:
    return Path(os.environ.get('CRANE_CONFIG_DIR', 'config'))


def scenario_path(name: str) -> Path:
    """Resolve a scenario given by name (a file in config/scenarios/) or by path."""
    candidate = Path(name)
    if candidate.suffix in ('.yaml', '.yml') or candidate.exists():
        return candidate
    known = sorted(path.stem for path in (config_dir() / 'scenarios').glob('*.yaml'))
    if name not in known:
        raise ConfigError('--scenario', name, f'unknown scenario (known: {", ".join(known)}; '
                          f'or give a YAML file)')
    return config_dir() / 'scenarios' / f'{name}.yaml'


def load(scenario: str | None, overrides: list[str]) -> CraneConfig:
    overlays = [scenario_path(scenario)] if scenario else []
    return load_config(config_dir() / 'crane.yaml', overlays, overrides)


def with_alpha(args: argparse.Namespace) -> list[str]:
    """Return the --set overrides, with --alpha (when given) as mpc.alpha."""
    return [*args.set, *([f'mpc.alpha={args.alpha}'] if args.alpha is not None else [])]


def solver_summary(reports) -> dict:
    """Per-period solver figures of an MPC run (the start-of-move plan counted apart)."""
    periods = [r for r in reports if r.status != 'hold']
    times = sorted(r.solve_time_s for r in periods[1:])
    return {
        'periods': len(periods),
        'softened_periods': [round(r.time, 6) for r in periods if r.softened],
        'statuses': sorted({r.status for r in periods}),
        'start_plan_ms': 1e3 * periods[0].solve_time_s,
        'start_plan_rounds': periods[0].convexification_rounds,
        'median_solve_ms': 1e3 * times[len(times) // 2] if times else None,
        'max_solve_ms': 1e3 * times[-1] if times else None,
        'max_iterations': max((r.iterations for r in periods[1:]), default=None),
    }


def format_metrics(metrics: dict) -> str:
    width = max(len(key) for key in metrics)
    lines = []
    for key, value in metrics.items():
        shown = f'{value:.6g}' if isinstance(value, float) else str(value)
        lines.append(f'  {key:<{width}}  {shown}')
    return '\n'.join(lines)


def write_trajectory_csv(path: Path, trajectory: Trajectory) -> None:
    """One row a plant sample: time, state, and what acts over the interval that follows."""
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['time_s', 'position_m', 'velocity_mps', 'swing_rad', 'swing_rate_radps',
                         'actuating_force_N', 'friction_N', 'disturbance_N',
                         f'command_{trajectory.command_kind}'])
        intervals = len(trajectory.actuating_force)
        for n, (time, state) in enumerate(zip(trajectory.time, trajectory.state)):
            acting = ((trajectory.actuating_force[n], trajectory.friction[n],
                       trajectory.disturbance[n], trajectory.command[n])
                      if n < intervals else ('', '', '', ''))
            writer.writerow([f'{time:.6f}', *(f'{x:.9g}' for x in state),
                             *(x if x == '' else f'{x:.9g}' for x in acting)])


def run_batch(args: argparse.Namespace) -> int:
    config = load(args.scenario, with_alpha(args))
    controller = start_controller(args.controller, config, None, (0.0, 0.0, 0.0, 0.0))
    trajectory = simulate(config, controller)
    alpha = config.mpc.alpha
    metrics = compute_metrics(trajectory, config, alpha)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2) + '\n')
    write_trajectory_csv(out / 'trajectory.csv', trajectory)
    written = [out / 'metrics.json', out / 'trajectory.csv']
    print(f'{args.controller} on {args.scenario or "crane.yaml"} (alpha = {alpha:g}), '
          f'batch closed loop over [0, T = {config.task.T:g} s] and a '
          f'{config.metrics.hold_window:g} s hold:')
    print(format_metrics(metrics))
    if controller.reports:
        summary = solver_summary(controller.reports)
        (out / 'solver.json').write_text(json.dumps(summary, indent=2) + '\n')
        written.append(out / 'solver.json')
        print(f'{config.mpc.solver.upper()} per period: median '
              f'{summary["median_solve_ms"]:.3f} ms, max {summary["max_solve_ms"]:.3f} ms, '
              f'{len(summary["softened_periods"])} softened')
    print('wrote ' + ', '.join(str(path) for path in written))
    if trajectory.stop_reason is not None:
        print(f'crane: the move was stopped: {trajectory.stop_reason}', file=sys.stderr)
        return 1
    return 0


def run_reproduce(args: argparse.Namespace) -> int:
    from crane_bringup import plots, reproduce
    out = Path(args.out)
    (out / 'figures').mkdir(parents=True, exist_ok=True)
    records, runs = [], {}

    def paper_case(name: str) -> CraneConfig:
        return load(name, [PAPER_SENSING, *args.set])
    for case in reproduce.cases():
        record, trajectory = reproduce.run_case(case, paper_case)
        records.append(record)
        runs[case] = trajectory
        print(f'  {case.controller:<9} alpha = {case.alpha:<4g} {case.scenario:<11} '
              f'E = {record["energy_J"]:.4f} J  max swing = {record["max_swing_rad"]:.4f} rad  '
              f'J = {record["objective"]:.4f}  terminal met: {record["terminal_met"]}')
    reproduce.write_results(out / 'results.json', records)
    baseline_records, nominal_runs = [], {}
    for controller, scenario in reproduce.baseline_cases():
        record, trajectory = reproduce.run_baseline(controller, scenario, paper_case)
        baseline_records.append(record)
        if scenario == 'nominal':
            nominal_runs[controller] = trajectory
        print(f'  {controller:<9} {scenario:<11} p(end) - p_d = '
              f'{1e3 * (record["end_position_m"] - record["p_d_m"]):+.3f} mm  max swing = '
              f'{record["run_max_swing_rad"]:.4f} rad  '
              f'arrival = {reproduce.shown_time(record["arrival_time_s"])} s')
    reproduce.write_results(out / 'baselines.json', baseline_records)
    smoothing = reproduce.smoothing_runs(paper_case)
    preparation = reproduce.preparation_cost(paper_case)
    print(f'commands prepared a period ahead, against the zero-delay setting:\n{preparation}')
    reproduce.write_tables(out / 'tables.md', records,
                           reproduce.smoothing_section(smoothing), baseline_records,
                           reproduce.sensor_noise_effect(paper_case,
                                                         lambda name: load(name, args.set)),
                           preparation)
    nominal = load(None, args.set).task
    task = plots.MoveTask(nominal.p_d, nominal.T)

    def plot(name: str, title: str, trajectories: dict, end_time: float) -> None:
        plots.plot_moves(out / 'figures' / name, title,
                         {label: plots.trajectory_series(run) for label, run in
                          trajectories.items()}, dict.fromkeys(trajectories, task),
                         end_time=end_time)
    for case in runs:
        if case.controller == 'mpc':
            pair = {'MPC': runs[case],
                    'open loop': runs[reproduce.Case('open_loop', case.alpha, case.scenario)]}
            if case.scenario in reproduce.PARAMETER_CHANGES:
                pair['MPC, constant parameters'] = runs[reproduce.Case('mpc', case.alpha,
                                                                       'nominal')]
            plot(f'alpha_{case.alpha:g}_{case.scenario}.png',
                 f'The MPC beside the open-loop optimum: {case.scenario}, '
                 f'alpha = {case.alpha:g}', pair, task.T + 1.0)
    plot('controllers_nominal.png', 'Nominal move: the MPC (alpha = 0.01) and the baselines',
         nominal_runs, task.T + reproduce.BASELINE_HOLD)
    checks = [*reproduce.target_checks(records), *reproduce.baseline_checks(baseline_records),
              *reproduce.smoothing_checks(smoothing)]
    if args.optimum:
        optimum = reproduce.optimum_runs(
            lambda overrides: load('nominal', [PAPER_SENSING, *args.set, *overrides]))
        reproduce.write_optimum(out / 'optimum.md', optimum)
        print(reproduce.optimum_table(optimum))
        checks += reproduce.optimum_checks(optimum)
    failed = [text for text, ok in checks if not ok]
    pictures = len(list((out / 'figures').glob('*.png')))
    print(f'wrote {out / "results.json"}, {out / "baselines.json"}, {out / "tables.md"} and '
          f'{pictures} figures in '
          f'{out / "figures"}')
    for text in failed:
        print(f'target not met: {text}')
    return 0


def valid_namespace(namespace: str) -> str:
    """Return ``namespace`` if ROS 2 takes it ('' for the root); ConfigError saying why not."""
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace
    if namespace:
        try:
            validate_namespace(namespace)
        except InvalidNamespaceException as error:
            reason = str(error).splitlines()[0].removeprefix('Invalid namespace: ')
            raise ConfigError('--namespace', namespace, reason) from None
    return namespace


def bag_of(args: argparse.Namespace) -> Path | None:
    """Return the bag a graph run records into: --bag, else OUT/bag; None with --no-bag."""
    return None if args.no_bag else Path(args.bag) if args.bag else Path(args.out) / 'bag'


def run_graph(args: argparse.Namespace) -> int:
    from crane_bringup import orchestrate
    namespace = valid_namespace(args.namespace)
    config = load(args.scenario, with_alpha(args))
    start_controller(args.controller, config, None, (0.0, 0.0, 0.0, 0.0))  # the goal check
    out = Path(args.out)
    bag = bag_of(args)
    if bag is not None and bag.exists():
        if args.bag:
            raise ConfigError('--bag', args.bag, 'exists: a bag is never written over')
        shutil.rmtree(bag)                   # the last run's, as everything else in --out
    options = orchestrate.RunOptions(
        config_file=config_dir() / 'crane.yaml',
        scenario_file=scenario_path(args.scenario) if args.scenario else None,
        overrides=with_alpha(args), controller=args.controller, mode=args.mode,
        out=out, bag=bag, namespace=namespace)
    try:
        graph = orchestrate.Graph(options, config, config_dir() / 'nodes.yaml')
    except orchestrate.GraphError as error:
        print(f'crane: {error}', file=sys.stderr)
        return 1
    print(f'{args.controller} on {args.scenario or "crane.yaml"} through the node graph '
          f'({args.mode}, ROS_DOMAIN_ID={options.domain_id}):', flush=True)
    previous = signal.signal(signal.SIGTERM, _interrupt)   # as Ctrl-C: the crane stops first
    try:
        with graph:
            graph.wait_connected()
            metrics, trajectory = graph.run_move()
    except (orchestrate.GraphError, KeyboardInterrupt) as error:
        interrupted = isinstance(error, KeyboardInterrupt)
        reason = 'interrupted (Ctrl-C or SIGTERM)' if interrupted else str(error)
        print(f'crane: the run failed: {reason}', file=sys.stderr)
        report_unfinished(graph, reason, bag)
        return 130 if interrupted else 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    for name, exit_text in graph.unclean_exits().items():
        print(f'crane: warning: {name} did not stop cleanly: {exit_text}', file=sys.stderr)
    (options.out / 'metrics.json').write_text(json.dumps(metrics, indent=2) + '\n')
    write_trajectory_csv(options.out / 'trajectory.csv', trajectory)
    print(format_metrics(metrics))
    print(f'wrote {options.out / "metrics.json"} and {options.out / "trajectory.csv"} (the '
          f'ground truth); node logs in {options.out / "logs"}')
    recording = bag is None or report_bag(bag, graph.recording_problem())
    return 0 if metrics['arrival_time_s'] is not None and recording else 1


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def report_unfinished(graph, reason: str, bag: Path | None) -> None:
    """Say how a run that failed left the crane, and write what it measured of the move."""
    out = graph.options.out
    if graph.rest is not None:
        print(f'crane: the crane was {graph.rest}', file=sys.stderr)
    partial = graph.partial_move()
    if partial is not None:
        metrics, trajectory = partial
        metrics['stopped_by'] = reason
        (out / 'metrics.json').write_text(json.dumps(metrics, indent=2) + '\n')
        write_trajectory_csv(out / 'trajectory.csv', trajectory)
        print(f'crane: wrote what was measured of the move, {metrics["ended_at_s"]:.4g} s of '
              f'it: {out / "metrics.json"} and {out / "trajectory.csv"}', file=sys.stderr)
    print(f'crane: node logs: {out / "logs"}', file=sys.stderr)
    if bag is not None:
        report_bag(bag, graph.recording_problem())


def report_bag(bag: Path, problem: str | None) -> bool:
    """Print where the bag is, or why it is incomplete; return whether it is whole."""
    from crane_bag.metadata import BagError
    from crane_bag.reader import Bag
    try:
        information = Bag(bag).information
    except BagError as error:
        problem = problem or str(error)
    if problem:
        print(f'crane: the recording failed: {problem}', file=sys.stderr)
        return False
    print(f'recorded {bag}: {information["message_count"]} messages on '
          f'{len(information["topics_with_message_count"])} topics (./crane bag info {bag})')
    return True


def run_up(args: argparse.Namespace) -> int:
    """``./crane up``: the node set as a service (crane_bringup/service.py)."""
    from crane_bringup import orchestrate, service
    bag = Path(args.record) if args.record else None
    if bag is not None and bag.is_dir() and any(bag.iterdir()):
        raise ConfigError('--record', args.record, 'has files: a bag is never written over')
    if args.hardware and args.scenario:
        raise ConfigError('--scenario', args.scenario, "is the simulator's: hardware mode "
                          'lays config/hardware.yaml over crane.yaml (use --set)')
    scenario = str(config_dir() / 'hardware.yaml') if args.hardware else args.scenario
    options = orchestrate.RunOptions(
        config_file=config_dir() / 'crane.yaml',
        scenario_file=scenario_path(scenario) if scenario else None,
        overrides=args.set, controller=args.controller, mode='realtime', out=Path(args.out),
        bag=bag, namespace=valid_namespace(args.namespace), hardware=args.hardware)
    try:
        return service.up(options, load(scenario, args.set), config_dir() / 'nodes.yaml')
    except orchestrate.GraphError as error:
        print(f'crane: {error}', file=sys.stderr)
        return 1


def run_drive_emulator(args: argparse.Namespace) -> int:
    """``./crane drive-emulator``: the emulated drive for hardware mode, in the foreground."""
    from crane_bringup import orchestrate, service
    from crane_core.drive_emulator import load_drive_config
    drive_file = Path(args.file) if args.file else config_dir() / 'drive_emulator.yaml'
    load_drive_config(drive_file)           # a bad file is named here, before anything starts
    options = orchestrate.RunOptions(       # the drive's process: its out, domain, namespace
        config_file=config_dir() / 'crane.yaml', scenario_file=None, overrides=[],
        controller='mpc', mode='realtime', out=Path(args.out),
        namespace=valid_namespace(args.namespace), hardware=True)
    try:
        return service.emulate_drive(options, drive_file)
    except orchestrate.GraphError as error:
        print(f'crane: {error}', file=sys.stderr)
        return 1


def run_switch(args: argparse.Namespace) -> int:
    from crane_bringup.service_clients import switch
    return switch(args.name, valid_namespace(args.namespace))


def run_status(args: argparse.Namespace) -> int:
    from crane_bringup.service_clients import status
    return status(valid_namespace(args.namespace))


def run_two_hosts(args: argparse.Namespace) -> int:
    """``./crane two-hosts``: the two-host check in network namespaces (root)."""
    from crane_bringup import netns_hosts
    from crane_bringup.domain import claim_domain
    from crane_bringup.errors import GraphError
    from crane_bringup.link_check import format_figures
    if os.geteuid() != 0:
        print('crane: two-hosts makes network namespaces: run it as root', file=sys.stderr)
        return 1
    claim = claim_domain()
    try:
        figures = netns_hosts.two_hosts(Path(args.out), claim.domain_id, config_dir())
    except GraphError as error:
        print(f'crane: {error}', file=sys.stderr)
        return 1
    finally:
        claim.release()
    print(format_figures(figures['link']))
    print(netns_hosts.format_probes(figures))
    failures = netns_hosts.missed(figures)
    (Path(args.out) / 'figures.json').write_text(json.dumps(figures, indent=2) + '\n')
    for failure in failures[len(figures['link']['failures']):]:
        print(f'target missed: {failure}')
    return 1 if failures else 0


def run_firewall(args: argparse.Namespace) -> int:
    """``./crane firewall --peer ADDR ...``: the nftables rule set, for ``nft -f -``."""
    from crane_bringup.domain import environment_domain
    from crane_bringup.firewall import ruleset
    domain_id = args.domain if args.domain is not None else environment_domain(default=0)
    print(ruleset(args.peer, domain_id), end='')
    return 0


def up_destinations(args: argparse.Namespace) -> list[Destination]:
    return [*out_destination(args),
            *([Destination('--record', Path(args.record))] if args.record else [])]


def add_service_commands(commands) -> None:
    """``up``, its drive emulator, its clients ``switch`` and ``status``: the shell's domain."""
    namespace_help = "the crane's namespace, as /crane1 (default: the root)"
    up = commands.add_parser('up', help='start the node set and keep it up, restarting a node '
                             'that dies, until SIGINT or SIGTERM (realtime)')
    up.add_argument('--hardware', action='store_true', help='a real drive publishes '
                    'measurements and takes the commands: no plant, no sensor node')
    up.add_argument('--controller', choices=CONTROLLER_NAMES, default='mpc')
    up.add_argument('--namespace', default='', help=namespace_help)
    up.add_argument('--record', metavar='DIR', help='record into this bag directory (a '
                    'restarted recorder into DIR_1, DIR_2, ...)')
    up.add_argument('--scenario', help='a name in config/scenarios/ or a YAML file')
    add_set_option(up)
    up.add_argument('--out', default='out/up', help='output directory: the node logs, the '
                    'parameters (default out/up)')
    up.set_defaults(handler=run_up, alpha=None, destinations=up_destinations)
    drive = commands.add_parser('drive-emulator', help='the emulated velocity-mode drive '
                                'for ./crane up --hardware, until SIGINT or SIGTERM')
    drive.add_argument('--namespace', default='', help=namespace_help)
    drive.add_argument('--file', help='its configuration (default config/drive_emulator.yaml)')
    drive.add_argument('--out', default='out/drive', help='output directory: its log, its '
                       'parameters (default out/drive)')
    drive.set_defaults(handler=run_drive_emulator, alpha=None, destinations=out_destination)
    switch = commands.add_parser('switch', help="set the running controller's "
                                 'controller_type (refused during a move)')
    switch.add_argument('name', choices=CONTROLLER_NAMES, metavar='NAME',
                        help=f'one of {", ".join(CONTROLLER_NAMES)}')
    switch.add_argument('--namespace', default='', help=namespace_help)
    switch.set_defaults(handler=run_switch, alpha=None)
    status = commands.add_parser('status', help='the crane nodes up, their topics connected, '
                                 'their last diagnostics; exit 1 if incomplete or in ERROR')
    status.add_argument('--namespace', default='', help=namespace_help)
    status.set_defaults(handler=run_status, alpha=None)
    hosts = commands.add_parser('two-hosts', help='the crane across two hosts (network '
                                'namespaces, root): moves, a 2 s cut of the link, a stranger')
    hosts.add_argument('--out', default='out/two-hosts', help='logs and figures.json '
                       '(default out/two-hosts)')
    hosts.set_defaults(handler=run_two_hosts, alpha=None, destinations=out_destination)
    firewall = commands.add_parser('firewall', help='print the nftables rule set that opens '
                                   "the crane's DDS ports to the named peers only")
    firewall.add_argument('--peer', action='append', default=[], metavar='ADDRESS',
                          help='an IPv4 address that may reach the crane (repeat for more)')
    firewall.add_argument('--domain', type=int, choices=range(0, 233), metavar='ID',
                          help="the ROS_DOMAIN_ID (default: the shell's, 0 when unset)")
    firewall.set_defaults(handler=run_firewall, alpha=None)


def run_bag_info(args: argparse.Namespace) -> int:
    from crane_bag.reader import Bag, describe
    print(describe(Bag(Path(args.bag))))
    return 0


def run_bag_recover(args: argparse.Namespace) -> int:
    from crane_bag.recovery import recover
    recovery = recover(Path(args.directory))
    for entry in recovery.files:
        print(entry.describe())
    for reason in recovery.not_carried:
        print(f'not carried over: {reason}')
    carried = ''.join(f', {name}' for name in recovery.carried)
    kept = sum(entry.kept for entry in recovery.files)
    print(f'wrote the bag {recovery.directory}: {kept} messages, metadata.yaml{carried} '
          f'(./crane bag info {recovery.directory}); {recovery.source} is as it was')
    return 0


def run_move(args: argparse.Namespace) -> int:
    from crane_bringup.move_command import move
    return move(args.to, getattr(args, 'in'), valid_namespace(args.namespace))


def run_replay(args: argparse.Namespace) -> int:
    from crane_bag.reader import Bag
    from crane_bringup import orchestrate, replay
    bag = Bag(Path(args.bag))
    if args.rerun:
        try:
            result = replay.rerun(bag, args.controller, args.set, Path(args.out))
        except orchestrate.GraphError as error:
            print(f'crane: the re-run failed: {error}', file=sys.stderr)
            return 1
        print(f'{bag.path} ({result.mode}) re-run through a fresh estimator and controller '
              f'(ROS_DOMAIN_ID={result.domain_id}; logs in {Path(args.out) / "logs"}):')
        tolerance = replay.TOLERANCE if args.tolerance is None else args.tolerance
        outside = result.outside(tolerance)
        print(f'  {"topic":<13}{"instant_s":>10}{"recorded":>14}{"re-run":>14}{"difference":>12}')
        for pair in result.pairs:
            mark = '  *' if pair in outside else ''
            print(f'  {pair.topic:<13}{pair.sample * result.t_0:>10.4f}{pair.recorded:>14.6g}'
                  f'{pair.rerun:>14.6g}{pair.difference:>12.3g}{mark}')
        print(f'  command instants compared  {result.compared}')
        for topic, (_, _, unit) in replay.COMMAND_TOPICS.items():
            largest = result.largest(topic)
            if largest is not None:
                print(f'  max |{topic} difference|  {largest.difference:.3g} {unit} at '
                      f'{largest.sample * result.t_0:.4f} s')
        print(f'  outside the tolerance      {len(outside)} (* above)')
        if result.filter_start is not None:
            covariance, first = result.filter_start
            print(f'  recorded filter            from {covariance} at sample 0, first '
                  f'measurement at {first * result.t_0:.4f} s (fitted to its estimates)')
        print(f'  max |estimate difference|  {result.estimate_difference:.3g} (fresh against '
              'recorded, any component)')
        if result.lost_from is not None:
            print(f'  the bag lost measurements  from sample {result.lost_from} (a best-effort '
                  'sensor, or a recorder too far behind): the re-run stops there')
        if result.after_the_move:
            print(f'  after the move             {result.after_the_move} (after its hold window: '
                  'not compared)')
        if result.beyond_the_bag:
            print(f'  beyond the bag             {result.beyond_the_bag} (their measurements '
                  'were not recorded)')
        if result.missing:
            print(f'  not answered               {len(result.missing)} (first sample '
                  f'{result.missing[0]})')
        within = result.within(tolerance)
        print(f'  within {tolerance:g}: {"yes" if within else "NO"} (m/s^2; the force '
              'x (M + m), the speed x t_c)')
        return 0 if within else 1
    options = replay.PlayOptions(
        rate=args.rate, loop=args.loop, start_offset_s=args.start_offset, topics=args.topics,
        remaps=dict(replay.parse_remap(text) for text in args.remap), clock_hz=args.clock,
        wait_for=args.wait_for)
    player = replay.Player(bag, options)
    try:
        count = player.play()
    except KeyboardInterrupt:
        return 130
    except orchestrate.GraphError as error:
        print(f'crane: {error}', file=sys.stderr)
        return 1
    finally:
        player.close()
    print(f'played {count} messages from {bag.path}')
    return 0


def run_report(args: argparse.Namespace) -> int:
    from crane_bringup.report import report
    out = Path(args.out)
    print(report([Path(bag) for bag in args.bags], out))
    print(f'wrote {out / "report.md"} and the figures in {out}')
    return 0


def run_bench(args: argparse.Namespace) -> int:
    if args.recording:
        return run_recording_bench(args)
    if args.realtime:
        return run_realtime_bench(args)
    if args.hardware:
        return run_hardware_bench(args)
    from crane_bringup import bench
    result = bench.run(lambda name: load(name, [PAPER_SENSING, *args.set]))
    return report_bench(args, bench.format_report(result), result)


def report_bench(args: argparse.Namespace, report: str, result: dict) -> int:
    """Print a bench's report and, with --json, write its figures."""
    print(report)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + '\n')
        print(f'wrote {args.json}')
    return 0


def demo_move(args: argparse.Namespace, mode: str):
    """Return the demo move's configuration and its RunOptions(out, bag) for a graph bench."""
    from crane_bringup import orchestrate
    overrides = ['mpc.alpha=0.01', *args.set]

    def options_for(out: Path, bag: Path | None = None) -> orchestrate.RunOptions:
        return orchestrate.RunOptions(
            config_file=config_dir() / 'crane.yaml', scenario_file=scenario_path('nominal'),
            overrides=overrides, controller='mpc', mode=mode, out=out, bag=bag)
    return load('nominal', overrides), options_for


def run_recording_bench(args: argparse.Namespace) -> int:
    from crane_bringup import recording_bench
    config, options = demo_move(args, 'lockstep')
    out = Path(args.out)
    result = recording_bench.measure(
        lambda recorded: options(out / ('recorded' if recorded else 'unrecorded'),
                                 out / 'recorded' / 'bag' if recorded else None),
        config, config_dir() / 'nodes.yaml', args.runs)
    return report_bench(args, recording_bench.format_report(result), result)


def run_hardware_bench(args: argparse.Namespace) -> int:
    """Hardware mode against the drive emulator: MOVES nominal moves there and back.

    Each sent as ``./crane move`` sends it (``move_command.move``); exit status 1 only when
    the graph fails or a move is refused: the report says which moves met the target.
    """
    from crane_bringup import hardware_bench, orchestrate
    if args.moves < 1:
        raise ConfigError('--moves', str(args.moves), 'must be at least 1')
    hardware = config_dir() / 'hardware.yaml'
    config = load(str(hardware), args.set)
    options = orchestrate.RunOptions(
        config_file=config_dir() / 'crane.yaml', scenario_file=hardware, overrides=args.set,
        controller='mpc', mode='realtime', out=Path(args.out), hardware=True)
    task = config.task
    targets = [task.p_d if move % 2 == 0 else 0.0 for move in range(args.moves)]
    try:
        with hardware_bench.hardware_graph(options, config, config_dir() / 'nodes.yaml',
                                           config_dir() / 'drive_emulator.yaml') as graph:
            results = hardware_bench.run_moves(graph, targets, task.T)
    except orchestrate.GraphError as error:
        print(f'crane: the bench failed: {error}', file=sys.stderr)
        return 1
    return report_bench(args, hardware_bench.format_report(results, task.T),
                        hardware_bench.summary(results))


def run_realtime_bench(args: argparse.Namespace) -> int:
    from crane_bringup import realtime_bench
    if args.load < 0:
        raise ConfigError('--load', str(args.load), 'must be a number of processes, >= 0')
    config, options = demo_move(args, 'realtime')
    result = realtime_bench.measure(lambda run: options(Path(args.out) / f'run{run + 1}'),
                                    config, config_dir() / 'nodes.yaml', args.runs, args.load)
    return report_bench(args, realtime_bench.format_report(result), result)


def run_faults(args: argparse.Namespace) -> int:
    from crane_bringup import faults
    bench = faults.Bench(config_dir(), Path(args.out))
    results = []
    for fault in (f for f in faults.FAULTS if not args.only or f.name in args.only):
        outcome = faults.run_row(fault, bench)
        print(faults.format_outcome(fault, outcome), flush=True)
        results.append((fault, outcome))
    print(faults.table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(faults.as_json(results), indent=2) + '\n')
        print(f'wrote {args.json}')
    failed = [fault.name for fault, outcome in results if not outcome.passed]
    print(f'{len(results) - len(failed)} of {len(results)} faults survived'
          + (f'; failed: {", ".join(failed)}' if failed else ''))
    return 1 if failed else 0


def run_fuzz(args: argparse.Namespace) -> int:
    from crane_bringup import faults, fuzz
    result = fuzz.fuzz(faults.Bench(config_dir(), Path(args.out)), args.messages,
                       lambda text: print(text, flush=True))
    print(fuzz.format_result(result))
    return 0 if result.passed else 1


def run_soak(args: argparse.Namespace) -> int:
    from crane_bringup import orchestrate, soak
    try:
        graph = soak.soak_graph(config_dir(), Path(args.out))
        result = soak.run(graph, args.moves,
                          lambda move: print(soak.format_move(move, args.moves), flush=True))
    except orchestrate.GraphError as error:          # the graph could not start
        print(f'crane: {error}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:                         # the graph was stopped on the way out
        print('crane: the soak was interrupted', file=sys.stderr)
        return 130
    print(soak.format_report(result))
    if args.json:
        Path(args.json).write_text(json.dumps(soak.as_json(result), indent=2) + '\n')
        print(f'wrote {args.json}')
    return 0 if result.outcome.passed else 1


def soak_moves(text: str) -> int:
    """Return the number of moves of a soak: more than the move its growth is measured from."""
    from crane_bringup.soak import BASELINE_MOVE
    if not text.isdigit() or int(text) <= BASELINE_MOVE:
        raise argparse.ArgumentTypeError(f'must be a whole number above {BASELINE_MOVE} '
                                         f'(growth is measured from move {BASELINE_MOVE} on), '
                                         f'got {text!r}')
    return int(text)


def energy_law(name: str) -> str:
    if name not in ('e2', 'tke', 'eem'):
        raise argparse.ArgumentTypeError(f'{name!r} is not one of e2, tke, eem')
    return name


def run_tune(args: argparse.Namespace) -> int:
    from crane_core import gain_tuning
    config = load(None, [PAPER_SENSING, *args.set])
    print(f'# ./crane tune: fastest arrival on the nominal task with the swing within '
          f'{gain_tuning.SWING_FRACTION:g} theta_max, Nelder-Mead, {gain_tuning.RUNS} runs '
          f'per law (crane_core/gain_tuning.py)')
    for law in args.laws or gain_tuning.TUNED_GAINS:
        gains = gain_tuning.tune(config, law)
        print(f'# {law}: cost {gain_tuning.cost(config, law, gains):.3f} s')
        for key, value in gains.items():
            print(f'  {key}: {value:g}')
    return 0


def out_destination(args: argparse.Namespace) -> list[Destination]:
    return [Destination('--out', Path(args.out))]


def graph_destinations(args: argparse.Namespace) -> list[Destination]:
    """OUT, and the bag: the recorder writes it, so a bad one would go unnoticed till the end."""
    bag = bag_of(args)
    return [*out_destination(args),
            *([Destination('--bag' if args.bag else '--out', bag)] if bag else [])]


def bench_destinations(args: argparse.Namespace) -> list[Destination]:
    return (json_and_out(args) if args.recording or args.realtime or args.hardware
            else json_destination(args))


def json_destination(args: argparse.Namespace) -> list[Destination]:
    return [Destination('--json', Path(args.json), directory=False)] if args.json else []


def json_and_out(args: argparse.Namespace) -> list[Destination]:
    return [*json_destination(args), *out_destination(args)]


def rerun_destinations(args: argparse.Namespace) -> list[Destination]:
    return out_destination(args) if args.rerun else []


def recover_destinations(args: argparse.Namespace) -> list[Destination]:
    return [Destination('DIRECTORY', Path(args.directory))]


def add_set_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--set', action='append', default=[], metavar='SECTION.KEY=VALUE',
                        help='override one configuration value (repeatable)')


def add_run_options(parser: argparse.ArgumentParser, out: str) -> None:
    parser.add_argument('--scenario', help='a name in config/scenarios/ or a YAML file')
    parser.add_argument('--alpha', type=float,
                        help='weight of energy against max swing in J, eq. (27) (mpc.alpha)')
    add_set_option(parser)
    parser.add_argument('--out', default=out, help=f'output directory (default {out})')


def add_bag_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', help='record into this bag directory, which must not exist '
                        "(default: OUT/bag, replacing the last run's)")
    parser.add_argument('--no-bag', action='store_true', help='do not record')


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog='./crane', description='The overhead crane stack.')
    commands = top.add_subparsers(dest='command', metavar='COMMAND')
    commands.add_parser('help', help='show this help')
    commands.add_parser('test', help='run every test and linter (handled by ./crane itself)')
    demo = commands.add_parser('demo', help="the main job: the paper's nominal move through "
                               'the node graph (./crane run of the MPC, alpha = 0.01)')
    add_run_options(demo, 'out/demo')
    add_bag_options(demo)
    demo.set_defaults(handler=run_graph, controller='mpc', scenario='nominal', mode='lockstep',
                      alpha=0.01, namespace='', destinations=graph_destinations)
    sim = commands.add_parser('simulate', help='one batch closed-loop run, no ROS')
    sim.add_argument('--controller', choices=CONTROLLER_NAMES, default='mpc')
    add_run_options(sim, 'out/simulate')
    sim.set_defaults(handler=run_batch, destinations=out_destination)
    graph = commands.add_parser('run', help='one move through the ROS 2 node graph')
    graph.add_argument('--controller', choices=CONTROLLER_NAMES, default='mpc')
    graph.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    graph.add_argument('--namespace', default='',
                       help="the crane's namespace, as /crane1 (its topics are relative)")
    add_run_options(graph, 'out/run')
    add_bag_options(graph)
    graph.set_defaults(handler=run_graph, destinations=graph_destinations)
    reproduce = commands.add_parser('reproduce', help='Sec. 5 of the paper, ours beside theirs')
    add_set_option(reproduce)
    reproduce.add_argument('--out', default='out/reproduce', help='output directory')
    reproduce.add_argument('--optimum', action='store_true',
                           help='also compare the MPC with the nonlinear optimum of the task on '
                                'three set-ups (optimum.md; adds about 3 min)')
    reproduce.set_defaults(handler=run_reproduce, alpha=None, destinations=out_destination)
    bench = commands.add_parser('bench', help='MPC solve times, OSQP beside Clarabel; or '
                                '--recording: what recording costs; or --realtime: commands '
                                'on time')
    add_set_option(bench)
    bench.add_argument('--json', help='also write the figures to this JSON file')
    mode = bench.add_mutually_exclusive_group()
    mode.add_argument('--recording', action='store_true',
                      help='instead: how much recording every topic slows a lockstep run')
    mode.add_argument('--realtime', action='store_true',
                      help='instead: the demo move in realtime, RUNS times: terminal errors, '
                      'deadline misses and how late the commands reach the drive')
    mode.add_argument('--hardware', action='store_true',
                      help='instead: hardware mode against the drive emulator, MOVES of the '
                      'nominal task there and back: errors at T + 1 s')
    bench.add_argument('--moves', type=int, default=10, help='--hardware: moves in a row')
    bench.add_argument('--runs', type=int, default=5,
                       help='--recording: runs each way; --realtime: runs')
    bench.add_argument('--load', type=int, default=0,
                       help='--realtime: processes that keep cores busy meanwhile')
    bench.add_argument('--out', default='out/bench',
                       help='--recording, --realtime, --hardware: output directory')
    bench.set_defaults(handler=run_bench, alpha=None, destinations=bench_destinations)
    bag = commands.add_parser('bag', help='bag tools: info, recover')
    bag_commands = bag.add_subparsers(dest='bag_command', metavar='BAG_COMMAND', required=True)
    info = bag_commands.add_parser('info', help='topics, types, counts, duration')
    info.add_argument('bag', help='a bag directory or an .mcap file')
    info.set_defaults(handler=run_bag_info, alpha=None)
    recover = bag_commands.add_parser('recover', help='write what is intact in a damaged or '
                                      'cut-off bag DIR into a new bag DIR-recovered')
    recover.add_argument('directory')
    recover.set_defaults(handler=run_bag_recover, alpha=None,
                         destinations=recover_destinations)
    play = commands.add_parser('replay', help='publish a bag as recorded (like ros2 bag play),'
                               ' or --rerun its move through fresh nodes')
    play.add_argument('bag', help='a bag directory or an .mcap file')
    play.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    play.add_argument('--loop', action='store_true', help='play again and again')
    play.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                      help='start S seconds into the bag')
    play.add_argument('--topics', nargs='+', help='only these topics')
    play.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                      help='publish topic FROM as TO (repeatable)')
    play.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0, metavar='HZ',
                      help='publish the bag time on /clock at HZ (default 40) instead of the '
                      'recorded /clock')
    play.add_argument('--wait-for', action='append', metavar='TOPIC',
                      help='start once TOPIC has a subscriber (repeatable)')
    play.add_argument('--rerun', action='store_true',
                      help="feed the bag's measurements and goal to a fresh estimator and "
                      'controller and compare their commands with the recorded ones')
    play.add_argument('--controller', choices=CONTROLLER_NAMES,
                      help='--rerun with this controller (default: the recorded one)')
    add_set_option(play)
    play.add_argument('--tolerance', type=float, default=None,
                      help='--rerun: largest acceleration difference that passes [m/s^2] '
                      '(the force x (M + m), the speed x t_c; default 1e-9, replay.TOLERANCE)')
    play.add_argument('--out', default='out/rerun', help='--rerun: output directory')
    play.set_defaults(handler=run_replay, alpha=None, destinations=rerun_destinations)
    move = commands.add_parser('move', help='send a move to a running crane (move_trolley '
                               'action): progress, Ctrl-C cancels')
    move.add_argument('--to', type=float, required=True, metavar='P', help='target p_d [m]')
    move.add_argument('--in', type=float, required=True, metavar='T', help='duration T [s]')
    move.add_argument('--namespace', default='', help="the crane's namespace (e.g. /crane1)")
    move.set_defaults(handler=run_move, alpha=None)
    report = commands.add_parser('report', help='metrics table and figures of bags, overlaid')
    report.add_argument('bags', nargs='+', metavar='BAG')
    report.add_argument('--out', default='out/report', help='output directory')
    report.set_defaults(handler=run_report, alpha=None, destinations=out_destination)
    faults = commands.add_parser('faults', help='the fault matrix: each fault against a live '
                                 'node graph, what must happen and what did')
    faults.add_argument('--only', nargs='+', metavar='NAME', choices=FAULT_NAMES,
                        help=f'only these rows: {", ".join(FAULT_NAMES)}')
    faults.add_argument('--json', help='also write the results to this JSON file')
    faults.add_argument('--out', default='out/faults', help='output directory (a folder a row)')
    faults.set_defaults(handler=run_faults, alpha=None, destinations=json_and_out)
    fuzz = commands.add_parser('fuzz', help='generated messages on every topic a node '
                               'subscribes while moves run: no crash, no bad command')
    fuzz.add_argument('--messages', type=int, default=10_000,
                      help='generated messages per topic (default 10000)')
    fuzz.add_argument('--out', default='out/fuzz', help='output directory (the node logs)')
    fuzz.set_defaults(handler=run_fuzz, alpha=None, destinations=out_destination)
    soak = commands.add_parser('soak', help='N moves there and back in one node graph, the '
                               'controller switched between moves: every move must arrive, '
                               'and no process may die or grow')
    soak.add_argument('--moves', type=soak_moves, default=100, metavar='N',
                      help='moves to run (default 100)')
    soak.add_argument('--json', help='also write the results to this JSON file')
    soak.add_argument('--out', default='out/soak', help='output directory (the node logs)')
    soak.set_defaults(handler=run_soak, alpha=None, destinations=json_and_out)
    add_service_commands(commands)
    tune = commands.add_parser('tune', help='tune the gains of the energy-based laws (33)-(35)')
    tune.add_argument('laws', nargs='*', type=energy_law, metavar='LAW',
                      help='e2, tke or eem (default: all three)')
    add_set_option(tune)
    tune.set_defaults(handler=run_tune, alpha=None)
    return top


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status. No traceback reaches the user.

    Bad input is one line on stderr and status 2, before anything starts; a reader that
    stops early (``./crane bag info BAG | head -1``) ends the command quietly, as it ends
    cat, with the status of a process stopped by SIGPIPE.
    """
    try:
        status = run_command(argv)
        sys.stdout.flush()                  # a closed pipe shows here, not at the exit
        return status
    except BrokenPipeError:
        discard_output()
        return 128 + signal.SIGPIPE


def discard_output() -> None:
    """Point stdout and stderr at /dev/null: Python flushes them again at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(devnull, stream.fileno())
        except (AttributeError, OSError, ValueError):     # not a file (pytest's capture)
            pass
    os.close(devnull)


def run_command(argv: list[str] | None) -> int:
    """Parse, check every place the command writes, run it; bad input is status 2."""
    cli = parser()
    args = cli.parse_args(argv)
    if not hasattr(args, 'handler'):
        cli.print_help()
        return 0
    if args.alpha is not None and not 0.0 <= args.alpha <= 1.0:
        cli.error(f'--alpha must be in [0, 1], got {args.alpha}')
    from crane_bag.metadata import BagError
    try:
        for destination in getattr(args, 'destinations', lambda _: [])(args):
            check_writable(destination)
        return args.handler(args)
    except (ConfigError, InfeasibleTaskError, BagError, ValueError) as error:
        print(f'crane: {error}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise
    except OSError as error:            # what the checks could not foresee: a full disk
        print(f'crane: {error.filename or "I/O"}: {error.strerror or error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
