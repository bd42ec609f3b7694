# FL FT-FC rule base for the pitch axis: Table 1 of the paper (configs/fuzzy/paper_table1.yaml)
# made odd-symmetric, FL(-u_f, -u_tau) = -FL(u_f, u_tau). Not the paper's table; format and
# inference: docs/fuzzy.md. Load it from a scenario in configs/ with
#   controller:
#     fuzzy:
#       rules: fuzzy/odd_symmetric.yaml
# (relative paths are relative to the scenario file's folder, ct_pin/sim/loop.py load_rules).
#
# Why: as printed, Table 1 is not odd-symmetric (docs/design.md section 4.5). In its row
# u_tau = Z, force NM maps to Z, so at u_tau ~ 0 every force input in [-0.5, 0] gives no tilt at
# all: a dead zone on the negative side only. A payload whose CG is centred stays near that row,
# cannot brake small negative errors and limit-cycles 4-40 cm off the goal.
#
# Construction: keep the half of the table the paper's text reasons about, the positive force
# inputs (columns Z, PM, PL, copied unchanged), and fill the negative columns by the mirror
#   rules[r][c] = -rules[4 - r][4 - c]   for c = NL, NM   (r, c index NL NM Z PM PL as 0..4),
# where -NL = PL, -NM = PM, -Z = Z. Column NM is column PM upside down and negated, column NL
# is column PL upside down and negated.
# Column Z maps to itself under the mirror, so it must already be odd: the paper's column Z is
# NL NM Z PM PL (top to bottom), and -reverse(NL NM Z PM PL) = NL NM Z PM PL. It is kept as
# printed; nothing had to be resolved.
# Result: row Z becomes NL NM Z PM PL (no dead zone, the same gain on both sides), and row NL
# becomes NL NL NL NM Z (monotone; the printed NL NM NL NM Z is not).
#
# The membership functions are those of paper_table1.yaml (five evenly spaced, symmetric about
# 0), so the odd table gives an odd output surface.

input_universe: [-1.0, 1.0]   # shared by u_f (force) and u_tau (torque), normalised
output_universe: [-1.0, 1.0]  # desired tilt / theta_max, normalised
output_resolution: 2001       # points of the discretised output universe (centroid grid)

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
# NL NM Z PM PL. Columns Z, PM, PL: Table 1 as printed; columns NL, NM: mirrored.
rules:
  #     u_f: NL  NM  Z   PM  PL
  - [NL, NL, NL, NM, Z]    # u_tau NL
  - [NL, NM, NM, Z, PM]    # u_tau NM
  - [NL, NM, Z, PM, PL]    # u_tau Z
  - [NM, Z, PM, PM, PL]    # u_tau PM
  - [Z, PM, PL, PL, PL]    # u_tau PL
