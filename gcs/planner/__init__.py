"""The chapter's mathematics as a pure library.

Numbers and numpy arrays in, frozen dataclasses out; no I/O, no clock, no logging, no asyncio,
no imports from the rest of ``gcs``.  Impossible input raises ``ValueError`` with a sentence.

Frame convention (the whole project uses it): a local east-north plane in metres (``x`` east,
``y`` north), headings in radians counter-clockwise from east (the chapter's ``theta``; ``pi/2``
is north), speeds in m/s, times in seconds.  A UAV is a Dubins vehicle (eq. 1) with constant
speed ``speed_m_s`` and minimum turn radius ``turn_radius_m`` (the chapter's R); its camera sees
a disk of radius ``camera_radius_m`` (the chapter's r) on the ground.
"""
