# A point mass hung from two anchors that slide along the top of a 2 m frame and two fixed ones
# below, smallest distance between the sliding anchors. Without a requirement the optimum puts both
# sliding anchors at one point, where their cables touch at every pose; the 10 mm cable clearance
# (requirements.clearance, docs/synthesis.md "Clearance and anchor spacing") keeps them apart, and
# the certified design is proven wrench-feasible and clear over the whole workspace.
# Try: wfw synth examples/synthesis/point-top-2-clearance.yaml -o out/point-top-2-clearance
name: point-top-2-clearance
robot:
  kind: point2
  anchors:
  - [-0.5, 1.0]
  - [0.5, 1.0]
  - [-1.0, -1.0]
  - [1.0, -1.0]
variables:
- {coords: 'anchors[0].x', min: -1.0, max: 1.0}
- {coords: 'anchors[1].x', min: -1.0, max: 1.0}
objective: {anchor_distance: 1.0}
requirements:
  workspace:
    min: [-0.2, -0.2]
    max: [0.2, 0.2]
  wrenches:
    min: [-2, -20]
    max: [2, -10]
  tensions: {min: 0.5, max: 40.0}
  clearance: {cables: 0.01}
options: {max_iterations: 10, starts: 1}
