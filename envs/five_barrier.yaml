# Paper Sec. 4.1 and Fig. 7b; Tables 3-6, row 'five_obs'
name: five_barrier
description: five vessels, the paper's barrier map
reference: Paper Sec. 4.1 and Fig. 7b; Tables 3-6, row 'five_obs'
n_vessels: 5
season: winter
barrier_map: paper
start_cells: [[5, 5], [5, 15], [5, 25], [5, 35], [5, 45]]   # cells (x, y) from the south-west cell centre
start_headings_deg: [0, 0, 0, 0, 0]   # degrees counter-clockwise from east
scenario_pool_size: 16
safety_distance_cells: 2.0
reward: paper
