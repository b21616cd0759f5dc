# The bc-aug cells of the InvertedPendulum-v4 ablations (issue 6), 3 seeds; minutes per cell.
# idrl sweep sweeps/invertedpendulum-bc-aug.yaml --workers 1
tasks: [InvertedPendulum-v4]
delays: [5, 10]
demos: [10, 100, 1000]
algos: [bc-aug]
seeds: [0, 1, 2]
