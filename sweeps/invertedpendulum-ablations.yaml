# The ablations of the InvertedPendulum-v4 grid: what the augmented state (bc-aug) and the auxiliary
# delay (idrl-noaux) add, 3 seeds.
tasks: [InvertedPendulum-v4]
delays: [5, 10]
demos: [10, 100, 1000]
algos: [bc-aug, idrl-noaux]
seeds: [0, 1, 2]
