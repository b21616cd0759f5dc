# bf16 autocast's learning parity (issue 4): IDRL on InvertedPendulum-v4, 100 demonstrations, the
# seeds of invertedpendulum-idrl-n100.yaml, run with --bf16 (folders runs/idrl+bf16/..., filed as
# their own idrl+bf16 rows beside the float32 ones).
# idrl sweep sweeps/invertedpendulum-idrl-bf16.yaml --workers 2
tasks: [InvertedPendulum-v4]
delays: [5, 10]
demos: [100]
algos: [idrl]
seeds: [0, 1, 2]
idrl:
  bf16: true
