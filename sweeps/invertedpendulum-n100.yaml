# The 100-demonstration column of InvertedPendulum-v4 for the baselines and the ablation (issue 5):
# dac, idrl-noaux and airl at delays 5 and 10, 3 seeds. Cells filed by any spec are skipped
# (airl D=5 seeds 0-1 and D=10 seed 0 are filed). For scale: an idrl cell's wall_s was about 3,000 s
# on one core here (dac and idrl-noaux do a little less per step), an airl cell's 1,300-1,500 s.
# idrl sweep sweeps/invertedpendulum-n100.yaml --workers 2
tasks: [InvertedPendulum-v4]
delays: [5, 10]
demos: [100]
algos: [dac, idrl-noaux, airl]
seeds: [0, 1, 2]
