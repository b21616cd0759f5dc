# The behaviour-cloning cells of Hopper-v4 (issue 6: Hopper cells as compute allows): bc and bc-aug
# on the 1,000-demonstration standard datasets at delays 5, 10 and 25, 5 seeds (the grid's count
# for bc; bc-aug, an ablation, needs 3 but costs as little). About 4 minutes per cell here; cells
# filed by any spec are skipped (seeds 0-2 were filed first).
# idrl sweep sweeps/hopper-bc.yaml --workers 1
tasks: [Hopper-v4]
delays: [5, 10, 25]
demos: [1000]
algos: [bc, bc-aug]
seeds: [0, 1, 2, 3, 4]
bc: {}
