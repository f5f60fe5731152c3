"""chassis-lab: the umbrella command (run, offline, bench)."""
import argparse
import json
import sys

from ..config import Scenario
from ..core.params import ParameterError, describe
from ..core.scenario import PLANT_PARAMS
from ..core.statefbk import DesignError
from .report import metric_descriptions, metrics_table

EPILOG = f"""\
plant parameters (set in the scenario's plant_node section or with --set NAME=VALUE):
{describe(PLANT_PARAMS)}

ride metrics:
{metric_descriptions()}
"""


def _scenario_args(p):
    p.add_argument('scenario', help='scenario file (a ROS 2 parameter file), e.g. '
                   'config/scenarios/bump_80kmh.yaml')
    p.add_argument('--controller', default=None,
                   help="suspension controller (default: the scenario's, else passive)")
    p.add_argument('--set', dest='overrides', action='append', default=[], metavar='NAME=VALUE',
                   help="override a plant parameter (e.g. duration=3) or NODE:NAME=VALUE; repeatable")
    p.add_argument('--compare', default=None, metavar='A,B,...',
                   help='run several controllers (e.g. passive,skyhook,lqr) and print one table '
                   'with the change against the first')
    p.add_argument('--plot', default=None, metavar='PNG',
                   help='save heave, pitch acceleration and actuator forces vs time')
    p.add_argument('--window', default=None, metavar='T0,T1', help='time window of the plot, s')
    p.add_argument('--json', action='store_true', help='print the results as JSON')


def build_parser():
    parser = argparse.ArgumentParser(
        prog='chassis-lab', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Vehicle chassis control research on a ROS 2 node graph.', epilog=EPILOG)
    sub = parser.add_subparsers(dest='command', required=True)

    run = sub.add_parser('run', formatter_class=argparse.RawDescriptionHelpFormatter,
                         help='run a scenario through the node graph (one process per node)',
                         description='Start plant_node and the controller nodes as processes, '
                         'wait for the end of the scenario, stop them and print the ride metrics '
                         'computed from what was observed on vehicle/state.', epilog=EPILOG)
    _scenario_args(run)
    run.add_argument('--mode', choices=('lockstep', 'realtime'), default=None,
                     help="plant timing (default: the scenario's, else lockstep)")
    run.add_argument('--domain-id', type=int, default=None,
                     help='ROS_DOMAIN_ID for the graph (default: a random one in 0-101)')
    run.add_argument('--out', default=None, help='run folder (default: runs/<scenario>-<time>)')
    run.add_argument('--quiet', action='store_true', help='no progress output')

    off = sub.add_parser('offline', formatter_class=argparse.RawDescriptionHelpFormatter,
                         help='run a scenario with the same core and no ROS (the graph\'s oracle)',
                         description='The closed loop of the node graph without ROS: same step '
                         'order, same delays, same metrics.', epilog=EPILOG)
    _scenario_args(off)

    lqr = sub.add_parser('lqr', help='design the LQR suspension and print K, weights and modes',
                         description='Design the thesis LQR (cost on body motion, body '
                         'accelerations through a cross term, and forces) and print the gain K '
                         '(u = -Kx) in the thesis\' state and corner order (1 FR, 2 FL, 3 RR, '
                         '4 RL), the weights and the open- and closed-loop modes.')
    lqr.add_argument('config', nargs='?', default=None,
                     help='a scenario or parameter file with a suspension_lqr_node section '
                     '(default: the thesis vehicle and weights)')
    lqr.add_argument('--set', dest='overrides', action='append', default=[], metavar='NAME=VALUE',
                     help='override a suspension_lqr_node parameter, e.g. lqr.w_q2=0.3')
    lqr.add_argument('--json', action='store_true', help='print the design as JSON')

    bench = sub.add_parser('bench', help='measure offline, lockstep and real-time performance')
    bench.add_argument('--duration', type=float, default=5.0,
                       help='simulated seconds per graph measurement (default 5)')
    bench.add_argument('--json', action='store_true', help='print the results as JSON')
    return parser


def _controllers(args, scenario):
    if args.compare:
        return [c.strip() for c in args.compare.split(',') if c.strip()]
    return [args.controller or scenario.launch.get('controller', 'passive')]


def _report(args, scenario, results, extra):
    """Print the metrics of each controller's run (table or JSON) and save the plot."""
    metrics = {name: m for name, (_, m) in results.items()}
    if args.plot:
        from ..core.ride import ride_model
        from .plots import ride_comparison_plot
        window = tuple(float(v) for v in args.window.split(',')) if args.window else None
        ride_comparison_plot(args.plot, ride_model(scenario.vehicle),
                             {name: snaps for name, (snaps, _) in results.items()}, window,
                             title=f'{scenario.name} ({scenario.plant["vehicle"]} vehicle)')
    if args.json:
        print(json.dumps({'scenario': str(scenario.path), 'metrics': metrics, **extra}, indent=1))
    else:
        print(metrics_table(metrics))
        if args.plot:
            print(f'\nplot: {args.plot}')


def cmd_offline(args):
    from ..core.metrics import ride_metrics
    from ..core.simulate import trajectory
    from .offline import run_offline
    scenario = Scenario(args.scenario, args.overrides)
    results = {}
    for name in _controllers(args, scenario):
        model, snapshots = run_offline(scenario, name)
        results[name] = (snapshots, ride_metrics(model, trajectory(snapshots)))
    _report(args, scenario, results, {})


def cmd_run(args):
    from .launcher import run_graph
    scenario = Scenario(args.scenario, args.overrides)
    results, runs = {}, {}
    for name in _controllers(args, scenario):
        if not args.quiet and not args.json:
            print(f'{scenario.name}: {scenario.launch.get("description", "")} [{name}]',
                  file=sys.stderr)
        out = f'{args.out}/{name}' if args.out and args.compare else args.out
        snapshots, metrics, info = run_graph(scenario, name, mode=args.mode,
                                             domain_id=args.domain_id, out_dir=out,
                                             progress=not args.quiet)
        results[name], runs[name] = (snapshots, metrics), info
    _report(args, scenario, results, {'runs': runs})
    if not args.json:
        for name, info in runs.items():
            print(f"run folder ({name}): {info['run_dir']}  ({info['wall_s']:.1f} s wall, "
                  f"{info['real_time_factor']:.2f}x real time)")


def cmd_lqr(args):
    from .lqr_report import lqr_report
    print(lqr_report(args.config, args.overrides, as_json=args.json))


def cmd_bench(args):
    from .bench import main as bench_main
    bench_main(args)


def main(argv=None):
    args = build_parser().parse_args(argv)
    from .launcher import RunError
    try:
        {'offline': cmd_offline, 'run': cmd_run, 'lqr': cmd_lqr,
         'bench': cmd_bench}[args.command](args)
    except (ParameterError, DesignError, RunError) as e:
        print(f'chassis-lab {args.command}: error: {e}', file=sys.stderr)
        sys.exit(1 if isinstance(e, RunError) else 2)
    except KeyboardInterrupt:
        print(f'chassis-lab {args.command}: interrupted; every node started was stopped',
              file=sys.stderr)
        sys.exit(130)


if __name__ == '__main__':
    main()
