# A chain of small islands running north-west to south-east across the box, with navigable gaps
# between them (each island about 20-35 km across).
name: island_chain
description: five small islands from 125.4 E 20.4 N to 128.3 E 16.9 N with gaps between them
units: lonlat
polygons:
  - [[125.25, 20.30], [125.55, 20.55], [125.70, 20.35], [125.40, 20.10]]
  - [[125.90, 19.60], [126.20, 19.85], [126.40, 19.55], [126.05, 19.35]]
  - [[126.60, 18.85], [126.95, 19.05], [127.10, 18.75], [126.80, 18.55]]
  - [[127.30, 18.05], [127.60, 18.30], [127.75, 18.00], [127.45, 17.80]]
  - [[127.95, 17.20], [128.25, 17.45], [128.45, 17.15], [128.15, 16.95]]
