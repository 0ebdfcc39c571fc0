# Paper Sec. 4.1 and Fig. 5a; Tables 3-6, row 'single'
name: single_barrier_free
description: one vessel, no barriers
reference: Paper Sec. 4.1 and Fig. 5a; Tables 3-6, row 'single'
n_vessels: 1
season: winter
barrier_map: null
start_cells: [[5, 5]]   # cells (x, y) from the south-west cell centre
start_headings_deg: [45]   # degrees counter-clockwise from east
scenario_pool_size: 16
safety_distance_cells: 2.0
reward: paper
