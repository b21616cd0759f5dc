# The behaviour-cloning cells of Hopper-v4 (issue 6: Hopper cells as compute allows): bc and bc-aug
# on the 1,000-demonstration standard datasets at delays 5, 10 and 25, 3 seeds (the grid asks 5 for
# bc; seeds 3-4 can follow). Minutes per cell; cells filed by any spec are skipped.
# idrl sweep sweeps/hopper-bc.yaml --workers 1
tasks: [Hopper-v4]
delays: [5, 10, 25]
demos: [1000]
algos: [bc, bc-aug]
seeds: [0, 1, 2]
bc: {}
