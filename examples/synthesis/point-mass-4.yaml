# A point-mass robot with 4 cables (kind point2): the anchors slide on the sides of a 2 m square
# frame (each one coordinate fixed on its side, the other free), with a mirror symmetry tie;
# the smallest sum of squared anchor distances is sought. Quick: a few seconds.
# Try: wfw synth examples/synthesis/point-mass-4.yaml -o out/point-mass-4
name: point-mass-4
robot:
  kind: point2
  cables: 4
  anchors: [[1.0, 0.5], [-0.5, 1.0], [-1.0, -0.5], [0.5, -1.0]]   # one per side of the frame
variables:
  - {coords: "anchors[0].y", min: -1.0, max: 1.0}                # x fixed at 1 (the right side)
  - {coords: "anchors[1].x", min: -1.0, max: 1.0}                # y fixed at 1 (the top)
ties:                                                             # point symmetry about the centre
  - {coords: "anchors[2].y", equals: "anchors[0].y", scale: -1}
  - {coords: "anchors[3].x", equals: "anchors[1].x", scale: -1}
objective:
  anchor_distance: 1.0
  max_tension: 0.01
requirements:
  workspace: {min: [-0.3, -0.3], max: [0.3, 0.3]}
  wrenches:  {min: [-5, -20], max: [5, -10]}      # a weight of 10 to 20 N and side loads
  tensions:  {min: 0.5, max: 30.0}
options:
  max_iterations: 10
