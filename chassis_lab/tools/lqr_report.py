"""chassis-lab lqr: the thesis LQR design, printed in the thesis' order and in the project's."""
import json

import numpy as np

from ..config import load_vehicle, node_params, parse_override
from ..core.controllers import SUSPENSION_NODE, SUSPENSION_PARAMS
from ..core.linsys import modes
from ..core.params import validate
from ..core.ride import CORNERS, DOF_NAMES, STATE_NAMES, THESIS_CORNER_ORDER, ride_model, thesis_permutations
from ..core.statefbk import design_ride_lqr

THESIS_STATES = ['z_c', 'theta', 'phi', 'z_u1', 'z_u2', 'z_u3', 'z_u4']
THESIS_STATES += ['d' + s for s in THESIS_STATES]
THESIS_INPUTS = ['u1', 'u2', 'u3', 'u4']


def lqr_report(config=None, overrides=(), as_json=False):
    """The design as text or JSON."""
    values = node_params([config], SUSPENSION_NODE) if config else {}
    values.update(dict(parse_override(o) for o in overrides))
    values = validate(SUSPENSION_PARAMS, values, SUSPENSION_NODE)
    model = ride_model(load_vehicle(values['vehicle']))
    res = design_ride_lqr(model, values)
    P_x, P_c = thesis_permutations()
    K_thesis = P_c @ res.K @ P_x.T
    weights = np.sqrt(np.diag(model.M))   # a mode belongs to the coordinate with most energy
    open_modes = modes(model.A, DOF_NAMES, weights)
    closed_modes = modes(model.A - model.B @ res.K, DOF_NAMES, weights)
    lqr_weights = {k: v for k, v in values.items() if k.startswith('lqr.')}
    if lqr_weights['lqr.w_q1'] < 0.0:    # the thesis' rule, shown as the value it gives
        lqr_weights['lqr.w_q1'] = 1.0 - lqr_weights['lqr.w_q2'] - lqr_weights['lqr.w_r1']
    if as_json:
        return json.dumps({
            'vehicle': values['vehicle'],
            'K': K_thesis.tolist(), 'states': THESIS_STATES, 'inputs': THESIS_INPUTS,
            'input_corners': dict(zip(THESIS_INPUTS, THESIS_CORNER_ORDER)),
            'K_project': res.K.tolist(), 'states_project': list(STATE_NAMES),
            'inputs_project': list(CORNERS),
            'closed_loop_poles': [[float(z.real), float(z.imag)] for z in res.poles],
            'open_loop_modes': [_mode(m) for m in open_modes],
            'closed_loop_modes': [_mode(m) for m in closed_modes],
            'weights': lqr_weights,
        }, indent=1)
    lines = [f"LQR gain K (u = -K x), vehicle '{values['vehicle']}', in units of 1e4",
             'rows: thesis corners 1 FR, 2 FL, 3 RR, 4 RL; columns: thesis states', '']
    lines.append('      ' + ''.join(f'{s:>8s}' for s in THESIS_STATES))
    for name, corner, row in zip(THESIS_INPUTS, THESIS_CORNER_ORDER, K_thesis / 1e4):
        lines.append(f'{name} {corner:2s}' + ''.join(f'{v:8.4f}' for v in row))
    lines += ['', 'weights: ' + ', '.join(f'{k[4:]} = {v:g}' for k, v in lqr_weights.items()), '',
              f"{'mode':14s} {'open loop':>18s} {'closed loop':>18s}"]
    for o, c in zip(open_modes, closed_modes):
        lines.append(f'{o.dof:14s} {o.frequency_hz:7.2f} Hz ζ {o.damping:5.3f}   '
                     f'{c.frequency_hz:7.2f} Hz ζ {c.damping:5.3f} ({c.dof})')
    return '\n'.join(lines)


def _mode(m):
    return {'dof': m.dof, 'frequency_hz': m.frequency_hz, 'damping': m.damping}
