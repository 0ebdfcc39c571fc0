# The paper's "barrier environment" (Sec. 4.1, Fig. 8): obstacles inside the 50 x 50-cell box that the
# vessels must avoid. The paper does not give their positions; these two blocks (cells) reproduce the
# setting's character: two obstacles in the vessels' way, clear of the start points on the west side.
name: paper
description: two rectangular obstacles in the middle of the box (the paper's barrier setting, positions ours)
units: cells
rectangles:
  - [18, 26, 24, 34]   # x_min, y_min, x_max, y_max (cells, inclusive of centres)
  - [30, 12, 36, 20]
