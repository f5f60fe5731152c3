# The veDYNA "limousine" demo vehicle exactly as the ride thesis coded it
# (shared spec ride_7dof_lqr.md §3). The anti-roll-bar rates are N·m/deg numbers inserted
# raw into K_sr beside spring rates in N/m, and the bars act in the body rows only: this is
# dimensionally inconsistent, but it is the model behind the thesis' printed LQR gain.
description: ride thesis vehicle, as coded (anti-roll bars raw, body rows only)
m_s: 1134.8        # kg, sprung mass
m_uf: 37.6         # kg, each front unsprung mass
m_ur: 43.0         # kg, each rear unsprung mass
I_x: 305.0         # kg·m², roll inertia
I_y: 1520.0        # kg·m², pitch inertia
b_f: 987.717       # N·s/m, front damper per corner
b_r: 858.568       # N·s/m, rear damper per corner
k_f: 17098.09      # N/m, front spring per corner
k_r: 27183.53      # N/m, rear spring per corner
k_t: 180000.0      # N/m, tyre vertical stiffness
t_f: 0.7025        # m, half front track
t_r: 0.6995        # m, half rear track
l_f: 1.275         # m, CG to front axle
l_r: 1.343         # m, CG to rear axle
arb_front: 2609.704   # front anti-roll bar (thesis: N·m/deg)
arb_rear: 196.6071    # rear anti-roll bar (thesis: N·m/deg)
arb_unit: raw         # inserted into K_sr as they stand
arb_on_wheels: false  # bar terms in the body rows of K_a only, as coded
