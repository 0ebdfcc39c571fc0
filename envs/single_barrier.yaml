# Paper Sec. 4.1 and Fig. 5b; Tables 3-6, row 'single_obs'
name: single_barrier
description: one vessel, the paper's barrier map
reference: Paper Sec. 4.1 and Fig. 5b; Tables 3-6, row 'single_obs'
n_vessels: 1
season: winter
barrier_map: paper
start_cells: [[5, 5]]   # cells (x, y) from the south-west cell centre
start_headings_deg: [45]   # degrees counter-clockwise from east
scenario_pool_size: 16
safety_distance_cells: 2.0
reward: paper
