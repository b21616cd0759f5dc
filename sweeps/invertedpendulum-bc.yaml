# The behaviour-cloning cells of the InvertedPendulum-v4 grid (issue 6): bc with the grid's 5 seeds
# and bc-aug with the ablations' 3, at 10, 100 and 1,000 demonstrations. Minutes per cell, so they
# fill the grid's columns while the hours-long cells wait; cells filed by any spec are skipped.
# idrl sweep sweeps/invertedpendulum-bc.yaml --workers 1
tasks: [InvertedPendulum-v4]
delays: [5, 10]
demos: [10, 100, 1000]
algos: [bc]
seeds: [0, 1, 2, 3, 4]
