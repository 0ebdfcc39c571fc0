# The paper's "barrier environment" (Sec. 4.1, Fig. 8; eq. 12 penalises entering an obstacle cell):
# obstacles inside the 50 x 50-cell box that the vessels must avoid. The paper does not give their
# positions; these two blocks (cells) reproduce the setting's character: one across the box's diagonal,
# in the way of the settings' start headings, one in the south-east, both clear of the start points.
name: paper
description: two rectangular obstacles, one across the diagonal and one south-east (positions ours)
units: cells
rectangles:
  - [20, 20, 26, 27]   # x_min, y_min, x_max, y_max (cells; a cell is blocked when its centre is inside)
  - [32, 8, 38, 16]
