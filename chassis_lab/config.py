"""Where config/ is, and how its files are read: vehicle sets and ROS 2 parameter files.

Scenario files are ordinary ROS 2 parameter files (``node_name: ros__parameters: ...``), so the
same file configures the nodes (``--ros-args --params-file``) and the offline runner.
"""
import os
from pathlib import Path
import sys

import yaml

from .core.params import ParameterError, flatten
from .core.ride import RideParams

LAUNCH_SECTION = 'chassis_lab'


def config_dir():
    """The config folder: $CHASSIS_LAB_CONFIG, else the source checkout's, else the installed one."""
    env = os.environ.get('CHASSIS_LAB_CONFIG')
    candidates = [Path(env)] if env else []
    candidates += [Path(__file__).resolve().parents[1] / 'config',
                   Path(sys.prefix) / 'share' / 'chassis_lab' / 'config']
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('chassis_lab')) / 'config')
    except Exception:   # not in an ament workspace: the other candidates decide
        pass
    for path in candidates:
        if (path / 'vehicles').is_dir():
            return path
    raise FileNotFoundError('chassis_lab config folder not found; set CHASSIS_LAB_CONFIG')


def _read_yaml(path):
    try:
        with open(path) as f:
            return yaml.safe_load(f) or {}
    except OSError as e:
        raise ParameterError(f'cannot read {path}: {e.strerror}') from None
    except yaml.YAMLError as e:
        raise ParameterError(f'{path} is not valid YAML: {e}') from None


def vehicle_path(name_or_path):
    """A vehicle set's file: a name in config/vehicles or a path."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml'):
        return path
    path = config_dir() / 'vehicles' / f'{name_or_path}.yaml'
    if not path.exists():
        known = sorted(p.stem for p in (config_dir() / 'vehicles').glob('*.yaml'))
        raise ParameterError(f"vehicle {name_or_path!r} not found; known sets: {', '.join(known)} "
                             f'(or give a path to a YAML file)')
    return path


def load_vehicle(name_or_path):
    """The :class:`RideParams` of a named set or a YAML file."""
    path = vehicle_path(name_or_path)
    try:
        return RideParams.from_mapping(_read_yaml(path), source=str(path))
    except (KeyError, TypeError, ValueError) as e:
        raise ParameterError(f'{path}: {e}') from None


def read_params_file(path):
    """{node_name: {dotted.param: value}} of a ROS 2 parameter file ('/**' applies to all)."""
    data = _read_yaml(path)
    if not isinstance(data, dict):
        raise ParameterError(f'{path}: expected a mapping of node names to ros__parameters')
    out = {}
    for node, body in data.items():
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ParameterError(f"{path}: section {node!r} has no 'ros__parameters'")
        out[str(node).lstrip('/')] = flatten(body['ros__parameters'] or {})
    return out


def node_params(files, node, overrides=None):
    """The flat parameters of ``node`` from parameter files (later files win) and overrides."""
    values = {}
    for path in files:
        sections = read_params_file(path)
        values.update(sections.get('**', {}))
        values.update(sections.get(node, {}))
    values.update(overrides or {})
    return values


def parse_override(text):
    """'duration=3' → ('duration', 3): the value is read as YAML (numbers, booleans, strings)."""
    if '=' not in text:
        raise ParameterError(f'--set expects NAME=VALUE, got {text!r}')
    name, raw = text.split('=', 1)
    value = yaml.safe_load(raw)
    if isinstance(value, str):
        try:
            value = float(value)   # YAML 1.1 reads 1e6 (no dot) as a string
        except ValueError:
            pass
    return name.strip(), value


def write_params_file(path, sections):
    """Write {node: {dotted.param: value}} as a ROS 2 parameter file (nested form)."""
    doc = {}
    for node, values in sections.items():
        tree = {}
        for name, value in values.items():
            *parents, leaf = name.split('.')
            d = tree
            for p in parents:
                d = d.setdefault(p, {})
            d[leaf] = value
        doc[node] = {'ros__parameters': tree}
    with open(path, 'w') as f:
        yaml.safe_dump(doc, f, sort_keys=False)


class Scenario:
    """A scenario file read and validated: launch settings, plant values and vehicle.

    ``overrides`` are 'name=value' for plant_node or 'node:name=value' for another node.
    """

    def __init__(self, path, overrides=()):
        from .core.params import validate
        from .core.scenario import PLANT_NODE, PLANT_PARAMS
        self.path = Path(path)
        if not self.path.exists():
            raise ParameterError(f'scenario {path} not found')
        self.overrides = {}
        for text in overrides:
            node, _, assignment = text.rpartition(':') if ':' in text.split('=', 1)[0] \
                else (PLANT_NODE, '', text)
            name, value = parse_override(assignment)
            self.overrides.setdefault(node, {})[name] = value
        self.launch = node_params([self.path], LAUNCH_SECTION, self.overrides.get(LAUNCH_SECTION))
        self.plant = validate(PLANT_PARAMS, self.node_values(PLANT_NODE), PLANT_NODE)
        self.vehicle = load_vehicle(self.plant['vehicle'])

    def node_values(self, node):
        """The flat parameters of ``node`` as the scenario and the overrides set them.

        A controller designs on the plant's vehicle unless its own section names another.
        """
        values = node_params([self.path], node, self.overrides.get(node))
        if node != 'plant_node' and hasattr(self, 'plant'):
            values.setdefault('vehicle', self.plant['vehicle'])
        return values

    def controller(self, name):
        """(ControllerSpec, validated node values) of controller ``name`` in this scenario."""
        from .core.controllers import controller_spec
        spec = controller_spec(name)
        return spec, spec.node_values(self.node_values(spec.node))

    @property
    def name(self):
        """The scenario's file stem."""
        return self.path.stem
