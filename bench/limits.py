"""Sane ranges of a scenario file, and the caps on work that grows with a tunnel.

A scenario describes a mine's tunnels, not the planet: numbers beyond these are
typos, and the geometry's work grows with them. docs/scenario-format.md
("Sane ranges") states them for users; `tunnelbench check` enforces them
before anything is built.
"""

from __future__ import annotations

MAX_COORD_M = 1e6  # |x| and |y| of every coordinate
MAX_LENGTH_M = 1e6  # every length, radius, margin and tolerance
MAX_WIDTH_M = 100.0  # every width
MAX_ANGLE_DEG = 360.0  # every heading and angle, either way
MIN_STEP_M = 1e-4  # resolutions: arc_tolerance, paper_spacing, paper_grid (if > 0), steps

# How much a file may hold: parsing, validating and checking each query pose take time.
MAX_FILE_BYTES = 1_000_000  # a scenario file (the bundled ones are 3-12 kB)
MAX_OUTLINE_BYTES = 2_000_000  # an outline file (WKT, GeoJSON, DXF)
MAX_QUERIES = 1_000  # each pose is checked exactly (about 0.7 ms a query)
MAX_OBSTACLES = 5_000
MAX_DRIFTS = 200  # drifts, or axes beside an outline: their junctions are found pairwise

# The work of building a tunnel grows with its walls: exact collision cuts them into
# pieces of at most min(MAX_WALL_SEGMENT, 2 x the machine's reach) (geometry/solids.py),
# and an outline without axes samples its boundary for the medial axis, whose cost
# grows with the square of the samples (geometry.tunnel.medial_axis). These caps keep
# `check` of any file within a few seconds (tests/test_cli_check.py measures it).
MAX_WALL_PIECES = 20_000
MAX_MEDIAL_SAMPLES = 2_000
# Each chamfer walks every wall of the region (geometry.tunnel.cut_chamfers): chamfers
# x wall pieces is the work; the generated networks use at most ~1400.
MAX_CHAMFER_WORK = 300_000
