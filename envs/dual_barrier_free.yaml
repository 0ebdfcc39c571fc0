# Paper Sec. 4.1 and Fig. 6a; Tables 3-6, row 'dual'
name: dual_barrier_free
description: two vessels, no barriers
reference: Paper Sec. 4.1 and Fig. 6a; Tables 3-6, row 'dual'
n_vessels: 2
season: winter
barrier_map: null
start_cells: [[5, 5], [5, 44]]   # cells (x, y) from the south-west cell centre
start_headings_deg: [45, -45]   # degrees counter-clockwise from east
scenario_pool_size: 16
safety_distance_cells: 2.0
reward: paper
