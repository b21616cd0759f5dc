# IDRL on InvertedPendulum-v4, 100 demonstrations, 3 seeds at delays 5 and 10 (issue 4's goals:
# mean final return >= 950 at D=5 and >= 850 at D=10). Part of invertedpendulum-main.yaml; cells
# filed by either spec count for both.
# idrl sweep sweeps/invertedpendulum-idrl-n100.yaml --workers 2
tasks: [InvertedPendulum-v4]
delays: [10, 5]
demos: [100]
algos: [idrl]
seeds: [0, 1, 2]
