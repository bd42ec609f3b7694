# rectangle_4 for any payload of 0.3-3 kg on its plate (docs/allocation.md section 7, "The
# presets for any payload"): configs/rectangle_4.yaml's gains, rescaled to the payload the URDF
# holds (gain_scaling: payload), with the controller settings that fly the allocation
# envelope's whole feasible region:
# - the odd-symmetric rule base (Table 1 without its dead zone, docs/fuzzy.md);
# - attitude torques as a couple across the payload (docs/controller.md, "Attitude torque as a
#   couple"), the FL reading each drone's feedback at the nominal share (fl_inputs: feedback)
#   and an attitude PD of 8 N m/rad per kg of payload (docs/controller.md, "The presets for
#   any payload");
# - the structured QP with the feedforward thrust law (docs/allocation.md section 6).
# Another payload: ct-pin make-urdf ... then --set urdf=PATH (or a scenario with base: this).
base: ../rectangle_4.yaml
name: rectangle_4_any_payload
controller:
  thrust_law: feedforward
  attitude_torque: couple
  fl_inputs: feedback
  attitude:
    kp: [4.0, 4.0, 0.5]  # 8 N m/rad per kg of the 0.5 kg reference payload
  fuzzy:
    rules: ../fuzzy/odd_symmetric.yaml
allocator:
  type: qp
