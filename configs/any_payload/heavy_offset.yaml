# The heavy offset triangle (configs/heavy_offset.yaml) for any payload of 0.3-3 kg, with the
# settings of configs/any_payload/rectangle_4.yaml (docs/allocation.md section 7, "The presets
# for any payload"; measured on this shape in docs/controller.md, "Gain scaling"): the odd-symmetric
# rules, attitude torques as a couple, the FL reading the feedback, the structured QP with the
# feedforward thrust law, and an attitude PD of 8 N m/rad per kg of payload: 12 at this
# preset's 1.5 kg reference (written as 4, the rectangle's, its 0.3 kg payload swung 2.7-4.2 cm
# at 30 s).
base: ../heavy_offset.yaml
name: heavy_offset_any_payload
controller:
  thrust_law: feedforward
  attitude_torque: couple
  fl_inputs: feedback
  attitude:
    kp: [12.0, 12.0, 0.5]  # 8 N m/rad per kg of the 1.5 kg reference payload
  fuzzy:
    rules: ../fuzzy/odd_symmetric.yaml
allocator:
  type: qp
