# The paper's headline cell (issue 4): IDRL on Hopper-v4, delay 5, all 1,000 demonstrations of the
# standard dataset, 1M environment steps (the paper's budget). About 8 hours of one core here
# (~35 steps/s): it runs across sessions, resuming from its checkpoint; its curve is in the run's
# metrics.jsonl until the cell is filed.
# idrl sweep sweeps/hopper-idrl-d5.yaml --workers 1
tasks: [Hopper-v4]
delays: [5]
demos: [1000]
algos: [idrl]
seeds: [0]
