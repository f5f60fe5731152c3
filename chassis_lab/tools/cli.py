"""chassis-lab: the umbrella command (run, offline, bench)."""
import argparse
import json
import sys

from ..config import Scenario
from ..core.params import ParameterError, describe
from ..core.scenario import PLANT_PARAMS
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

    bench = sub.add_parser('bench', help='measure offline, lockstep and real-time performance')
    bench.add_argument('--duration', type=float, default=5.0,
                       help='simulated seconds per graph measurement (default 5)')
    bench.add_argument('--json', action='store_true', help='print the results as JSON')
    return parser


def _controller(args, scenario):
    return args.controller or scenario.launch.get('controller', 'passive')


def _print_results(args, label, metrics, extra):
    if args.json:
        print(json.dumps({'controller': label, 'metrics': metrics, **extra}, indent=1))
    else:
        print(metrics_table({label: metrics}))


def cmd_offline(args):
    from ..core.controllers import controller_spec
    from ..core.scenario import build_plant
    from ..core.simulate import run, trajectory
    from ..core.metrics import ride_metrics
    scenario = Scenario(args.scenario, args.overrides)
    controller = _controller(args, scenario)
    plant = build_plant(scenario.plant, scenario.vehicle)
    spec = controller_spec(controller)
    law = spec.build(spec.node_values(scenario.node_values(spec.node)), plant.model)
    snapshots = run(plant, law)
    _print_results(args, controller, ride_metrics(plant.model, trajectory(snapshots)),
                   {'scenario': str(scenario.path)})


def cmd_run(args):
    from .launcher import run_graph
    scenario = Scenario(args.scenario, args.overrides)
    controller = _controller(args, scenario)
    if not args.quiet and not args.json:
        print(f'{scenario.name}: {scenario.launch.get("description", "")} [{controller}]',
              file=sys.stderr)
    _, metrics, info = run_graph(scenario, controller, mode=args.mode, domain_id=args.domain_id,
                                 out_dir=args.out, progress=not args.quiet)
    _print_results(args, controller, metrics, {'scenario': str(scenario.path), 'run': info})
    if not args.json:
        print(f"\nrun folder: {info['run_dir']}  ({info['wall_s']:.1f} s wall, "
              f"{info['real_time_factor']:.2f}x real time)")


def cmd_bench(args):
    from .bench import main as bench_main
    bench_main(args)


def main(argv=None):
    args = build_parser().parse_args(argv)
    from .launcher import RunError
    try:
        {'offline': cmd_offline, 'run': cmd_run, 'bench': cmd_bench}[args.command](args)
    except (ParameterError, RunError) as e:
        print(f'chassis-lab {args.command}: error: {e}', file=sys.stderr)
        sys.exit(2 if isinstance(e, ParameterError) else 1)
    except KeyboardInterrupt:
        print(f'chassis-lab {args.command}: interrupted; every node started was stopped',
              file=sys.stderr)
        sys.exit(130)


if __name__ == '__main__':
    main()
