# The L-shaped plate (configs/l_shape_4.yaml) for any payload of 0.3-3 kg, with the settings of
# configs/any_payload/rectangle_4.yaml (docs/allocation.md section 7, "The presets for any
# payload"; measured on this shape in docs/controller.md, "Gain scaling"): the odd-symmetric
# rules, attitude torques as a couple, the FL reading the feedback, an attitude PD of
# 8 N m/rad per kg of payload, the structured QP with the feedforward thrust law.
base: ../l_shape_4.yaml
name: l_shape_4_any_payload
controller:
  thrust_law: feedforward
  attitude_torque: couple
  fl_inputs: feedback
  attitude:
    kp: [2.4, 2.4, 0.5]  # 8 N m/rad per kg of the 0.3 kg reference payload
  fuzzy:
    rules: ../fuzzy/odd_symmetric.yaml
allocator:
  type: qp
