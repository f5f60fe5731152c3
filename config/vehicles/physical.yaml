# The same vehicle with consistent units: the anti-roll-bar roll stiffness (N·m/deg) is
# converted to the coupling rate r = 2·K_phi/(2t)² (N/m) of K_sr, and the bar acts between
# body and wheel (symmetric stiffness matrix).
description: ride thesis vehicle, consistent units (anti-roll bars converted, on body and wheels)
m_s: 1134.8        # kg
m_uf: 37.6         # kg
m_ur: 43.0         # kg
I_x: 305.0         # kg·m²
I_y: 1520.0        # kg·m²
b_f: 987.717       # N·s/m
b_r: 858.568       # N·s/m
k_f: 17098.09      # N/m
k_r: 27183.53      # N/m
k_t: 180000.0      # N/m
t_f: 0.7025        # m
t_r: 0.6995        # m
l_f: 1.275         # m
l_r: 1.343         # m
arb_front: 2609.704   # N·m/deg, front anti-roll-bar roll stiffness
arb_rear: 196.6071    # N·m/deg, rear anti-roll-bar roll stiffness
arb_unit: Nm_per_deg
arb_on_wheels: true
