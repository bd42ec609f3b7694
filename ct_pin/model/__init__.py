"""The assembly model: URDF loading, geometry, rotor layouts, grasp matrix, generated shapes."""
