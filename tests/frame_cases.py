"""One table of frame-range and frame-token cases, run through `tessera render`
(tests/cli/test_frame_tokens.py) and `tessera submit` (tests/farm/test_frames.py): the
two commands share one grammar (renderer/frames.py) and must agree on every row."""

# A frame range and the frames it names, sorted and de-duplicated, end inclusive.
RANGES = [
    ("5", [5]),
    ("1-5", [1, 2, 3, 4, 5]),
    ("1-10x3", [1, 4, 7, 10]),
    ("1-9:4", [1, 5, 9]),
    ("1-100x50", [1, 51]),
    ("1,5,9", [1, 5, 9]),
    ("10-12, 1-3", [1, 2, 3, 10, 11, 12]),
    ("5,5,1-2", [1, 2, 5]),
    ("-3--1", [-3, -2, -1]),
    (" 1 - 5 x 2 ", [1, 3, 5]),
]

# Fractional frames: `tessera render` renders them, a farm job refuses them.
FRACTIONAL_RANGES = [
    ("10-12x0.5", [10, 10.5, 11, 11.5, 12]),
    ("12.5", [12.5]),
]

# Not frame ranges, in either command.
BAD_RANGES = ["", "a", "a-b", "1-", "5-1", "1--5", "1-10x0", "1-10x-2", "1..5", "1,,2", "1-1000000"]

# An output name, a whole frame, and the name written for that frame.
TOKENS = [
    ("beauty.$F4.exr", 7, "beauty.0007.exr"),
    ("beauty.$F.exr", 7, "beauty.7.exr"),
    ("beauty.${F3}.exr", 42, "beauty.042.exr"),
    ("beauty.${F}.exr", 42, "beauty.42.exr"),
    ("beauty.<F4>.exr", 12, "beauty.0012.exr"),
    ("beauty.<F>.exr", 12, "beauty.12.exr"),
    ("beauty.%04d.exr", 101, "beauty.0101.exr"),
    ("beauty.%d.exr", 101, "beauty.101.exr"),
    ("beauty.$FF.exr", 7, "beauty.7.exr"),
    ("beauty.${FF}.exr", 7, "beauty.7.exr"),
    ("beauty.$F4.exr", -3, "beauty.-0003.exr"),
    ("shot_$F4/beauty.$F4.exr", 3, "shot_0003/beauty.0003.exr"),
]
