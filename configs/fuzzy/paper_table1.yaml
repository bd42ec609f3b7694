# FL FT-FC rule base for the pitch axis: Table 1 of the paper (section 5.4), as printed.
# Format and inference: docs/fuzzy.md. Loaded by ct_pin.control.fuzzy.load_rule_base; the same data
# is built in code by ct_pin.control.fuzzy.paper_rule_base() (a test keeps the two equal).
#
# All universes are normalised: the controller divides u_f by a force scale and u_tau by a
# torque scale, clips both to input_universe, and multiplies the output by theta_max.
# The paper does not give its membership functions (Fig. 3 is not in the text): these are five
# evenly spaced ones, triangles with feet at the neighbouring peaks, shoulders at the edges.

input_universe: [-1.0, 1.0]   # shared by u_f (force) and u_tau (torque), normalised
output_universe: [-1.0, 1.0]  # desired tilt / theta_max, normalised
output_resolution: 2001       # points of the discretised output universe (centroid grid)

# kind and params as scikit-fuzzy's trimf [a, b, c] / trapmf [a, b, c, d]; a shoulder is a
# trapezoid whose flat top runs past the universe edge.
input_mfs:
  NL: {kind: trapmf, params: [-1.5, -1.5, -1.0, -0.5]}
  NM: {kind: trimf, params: [-1.0, -0.5, 0.0]}
  Z: {kind: trimf, params: [-0.5, 0.0, 0.5]}
  PM: {kind: trimf, params: [0.0, 0.5, 1.0]}
  PL: {kind: trapmf, params: [0.5, 1.0, 1.5, 1.5]}

output_mfs:
  NL: {kind: trapmf, params: [-1.5, -1.5, -1.0, -0.5]}
  NM: {kind: trimf, params: [-1.0, -0.5, 0.0]}
  Z: {kind: trimf, params: [-0.5, 0.0, 0.5]}
  PM: {kind: trimf, params: [0.0, 0.5, 1.0]}
  PL: {kind: trapmf, params: [0.5, 1.0, 1.5, 1.5]}

# rules[row][col]: row = u_tau (torque) label, column = u_f (force) label, both in the order
# NL NM Z PM PL. Not odd-symmetric, on purpose: it is the paper's table (docs/design.md section 4.5).
rules:
  #     u_f: NL  NM  Z   PM  PL
  - [NL, NM, NL, NM, Z]    # u_tau NL
  - [NM, NM, NM, Z, PM]    # u_tau NM
  - [NM, Z, Z, PM, PL]     # u_tau Z
  - [Z, Z, PM, PM, PL]     # u_tau PM
  - [Z, PM, PL, PL, PL]    # u_tau PL
