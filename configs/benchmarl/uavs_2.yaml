# BenchMARL task `marl_mec/uavs_2`: the multi-UAV extension, M = 2 UAVs serving K = 30 users.
num_users: 30
num_uavs: 2
