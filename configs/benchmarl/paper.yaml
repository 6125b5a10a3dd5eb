# BenchMARL task `marl_mec/paper`: the paper's scenario (K = 15 users, one UAV). Keys are scenario fields
# (`marl-mec scenario show` lists them); the paper's values for every field not given.
{}
