# Planar 6-cable robot for the paper's Section VIII-A requirements (Gouttefarde, Daney, Merlet 2011):
# the crossed platform of planar-4.yaml with two more cables attached at the middle of its long
# sides, crossed too; the six anchors are free within a 1.2 m square frame; the smallest frame
# footprint is sought. A case with several local optima: the multi-start (options.starts) matters.
# Try: wfw synth examples/synthesis/planar-6.yaml -o out/planar-6
name: planar-6
robot:
  kind: planar
  cables: 6
  anchors:     [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [0.5, 0.0], [-0.5, 0.0]]   # start values
  attachments: [[0.1, -0.05], [-0.1, -0.05], [-0.1, 0.05], [0.1, 0.05], [-0.1, 0.0], [0.1, 0.0]]  # fixed
variables:
  - {coords: "anchors[*]", min: -0.6, max: 0.6}
objective:
  footprint: 1.0
requirements:
  workspace: {min: [-0.2, -0.2, -0.6283185307179586], max: [0.2, 0.2, 0.6283185307179586]}
  wrenches:  {min: [-10, -10, -0.5], max: [10, 10, 0.5]}
  tensions:  {min: 1.0, max: 50.0}
options:
  max_iterations: 20
  eps_position: 0.04
  eps_orientation: 0.04
  min_eps_position: 2.44140625e-06     # 0.04 / 2^14: in 3-D the undecided layer stays thin, so
  min_eps_orientation: 2.44140625e-06  # fine proofs are cheap (margin 0.000625: 22,000 boxes)
  refine_steps: 14
  delta_resolution: 0.0001
