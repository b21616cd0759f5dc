# The InvertedPendulum-v4 grid of issue 6: the paper's methods, 5 seeds.
# idrl sweep sweeps/invertedpendulum-main.yaml --workers 2   (tens of CPU-hours: resumable, run it across sessions)
tasks: [InvertedPendulum-v4]
delays: [5, 10]
demos: [10, 100, 1000]
algos: [idrl, dac, airl, bc]
seeds: [0, 1, 2, 3, 4]
