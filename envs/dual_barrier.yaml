# Paper Sec. 4.1 and Fig. 6b; Tables 3-6, row 'dual_obs'
name: dual_barrier
description: two vessels, the paper's barrier map
reference: Paper Sec. 4.1 and Fig. 6b; Tables 3-6, row 'dual_obs'
n_vessels: 2
season: winter
barrier_map: paper
start_cells: [[5, 5], [5, 44]]   # cells (x, y) from the south-west cell centre
start_headings_deg: [45, -45]   # degrees counter-clockwise from east
scenario_pool_size: 16
safety_distance_cells: 2.0
reward: paper
