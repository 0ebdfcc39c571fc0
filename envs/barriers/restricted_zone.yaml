# A restricted area (e.g. a military exercise or a closed fishing ground) the vessels may not enter,
# plus a smaller exclusion zone around a moored installation.
name: restricted_zone
description: a 1 x 1 degree exclusion zone at 126-127 E, 18-19 N and a 0.3-degree zone at 127.8 E 19.8 N
units: lonlat
rectangles:
  - [126.0, 18.0, 127.0, 19.0]
  - [127.65, 19.65, 127.95, 19.95]
