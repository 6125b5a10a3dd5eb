# BenchMARL task `marl_mec/users_9`: the paper's scenario with K = 9 users (the smallest point of its users figure).
num_users: 9
