# A small campaign: two specifications x one seed x two first margins, two processes at a time.
# Try: wfw campaign examples/synthesis/campaign.yaml -o out/campaign   (run it again: it resumes)
name: margins
specs: [point-mass-4.yaml, planar-4.yaml]
seeds: [0]
grid:
  delta: [0.02, 0.05]
options:
  max_iterations: 10
workers: 2
