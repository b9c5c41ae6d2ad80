"""Ground-control mission service for coordinated convoy protection by teams of UAVs.

Frames and units (used everywhere in this package; see also ``gcs.planner``):

* Positions are in a local **east-north** plane in metres whose origin is the mission origin
  (``x_m`` east, ``y_m`` north).  Altitudes are metres above the origin (``alt_m``).
* Headings are radians **counter-clockwise from east** (the chapter's ``theta``), so
  ``heading_rad = pi/2`` points north.  Compass headings (clockwise from north, degrees) occur
  only at the MAVLink edge and are converted there.
* Speeds are m/s, times are seconds, angular rates rad/s.
* Geodetic (WGS84 latitude/longitude) <-> local conversion happens only at the edges
  (vehicle drivers, API, scenario files), never inside the planner.
"""

__version__ = "0.1.0"
