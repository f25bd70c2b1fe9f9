"""Fixed vocabularies of the synthetic world: room categories, object classes, colours.

The 11 room categories are those of the room-classification study on R2R; their order is the
label index used by the room-classification head.
"""

ROOM_TYPES = (
    "bathroom",
    "bedroom",
    "dining room",
    "hallway",
    "kitchen",
    "living room",
    "lobby",
    "office",
    "outdoors",
    "stairs",
    "other room",
)
NUM_ROOM_TYPES = len(ROOM_TYPES)
ROOM_INDEX = {name: i for i, name in enumerate(ROOM_TYPES)}

OBJECT_CLASSES = (
    "chair",
    "table",
    "sofa",
    "bed",
    "sink",
    "toilet",
    "bathtub",
    "fridge",
    "stove",
    "counter",
    "tv",
    "lamp",
    "plant",
    "desk",
    "bookshelf",
    "painting",
    "piano",
    "rug",
    "cabinet",
    "mirror",
    "bench",
)
NUM_OBJECT_CLASSES = len(OBJECT_CLASSES)
OBJECT_INDEX = {name: i for i, name in enumerate(OBJECT_CLASSES)}

COLOURS = ("red", "blue", "green", "white", "black", "brown", "yellow", "gray")
NUM_COLOURS = len(COLOURS)
COLOUR_INDEX = {name: i for i, name in enumerate(COLOURS)}

# sRGB in [0, 1] for the renderer and the top-down maps.
COLOUR_RGB = (
    (0.80, 0.12, 0.12),
    (0.15, 0.25, 0.80),
    (0.15, 0.65, 0.20),
    (0.95, 0.95, 0.95),
    (0.08, 0.08, 0.08),
    (0.50, 0.30, 0.12),
    (0.95, 0.85, 0.15),
    (0.55, 0.55, 0.55),
)
# Wall colour per room category (renderer, maps). Chosen to be distinct from each other.
ROOM_RGB = (
    (0.70, 0.85, 0.90),  # bathroom
    (0.85, 0.75, 0.85),  # bedroom
    (0.95, 0.80, 0.60),  # dining room
    (0.85, 0.85, 0.75),  # hallway
    (0.95, 0.95, 0.70),  # kitchen
    (0.75, 0.90, 0.70),  # living room
    (0.90, 0.70, 0.65),  # lobby
    (0.70, 0.75, 0.95),  # office
    (0.55, 0.80, 0.55),  # outdoors
    (0.80, 0.70, 0.55),  # stairs
    (0.80, 0.80, 0.80),  # other room
)

# Appearance v2 (``appearance="v2"``): wall, floor and ceiling colours and patterns are drawn per room *instance*
# from these palettes, shared by every room type, so the colour says nothing about the category (the room is
# known by its furniture, size and neighbours). Every shade the renderer makes of them (wall / floor / ceiling
# shading times the pattern factors) stays >= 0.04 per channel from every object colour and its cap shade, so
# colour thresholding of objects is not fooled by a wall (tests/test_appearance.py checks it). Index -1 in the
# house's name fields means v1 (colour by room type).
APPEARANCES = ("v1", "v2")
WALL_COLOURS = ("off-white", "cream", "beige", "light gray", "pale blue", "pale green", "pale yellow", "peach",
                "lavender", "sage", "terracotta", "slate blue")
WALL_RGB = (
    (0.92, 0.90, 0.80),
    (0.93, 0.87, 0.72),
    (0.82, 0.74, 0.62),
    (0.76, 0.78, 0.86),
    (0.70, 0.80, 0.88),
    (0.74, 0.84, 0.70),
    (0.98, 0.93, 0.62),
    (0.93, 0.76, 0.64),
    (0.78, 0.74, 0.88),
    (0.64, 0.72, 0.58),
    (0.76, 0.50, 0.40),
    (0.44, 0.52, 0.68),
)
WALL_PATTERNS = ("plain", "striped", "panelled")  # panelled: a darker band below 0.9 m (wainscot)
FLOOR_MATERIALS = ("oak", "walnut", "light tile", "dark tile", "gray carpet", "blue carpet", "beige carpet",
                   "terracotta tile", "concrete", "marble")
FLOOR_RGB = (
    (0.70, 0.52, 0.34),
    (0.42, 0.30, 0.22),
    (0.92, 0.86, 0.76),
    (0.36, 0.38, 0.42),
    (0.62, 0.62, 0.66),
    (0.38, 0.44, 0.64),
    (0.80, 0.72, 0.58),
    (0.74, 0.44, 0.32),
    (0.68, 0.66, 0.62),
    (0.98, 0.90, 0.84),
)
FLOOR_PATTERNS = ("plain", "planks", "tiles")
FLOOR_PATTERN = (1, 1, 2, 2, 0, 0, 0, 2, 0, 2)  # per FLOOR_MATERIALS entry
CEILING_COLOURS = ("white", "off-white", "cream", "light gray")
CEILING_RGB = ((0.99, 0.97, 0.86), (0.92, 0.90, 0.80), (0.93, 0.87, 0.72), (0.76, 0.78, 0.86))
# Brightness factor of the darker half of each pattern (1.0 on the lighter half and on plain surfaces).
WALL_PATTERN_SHADE = (1.0, 0.92, 0.86)
FLOOR_PATTERN_SHADE = (1.0, 0.90, 0.86)
STRIPE_PERIOD = 0.4  # metres (wall stripes: dark / light halves of 0.2 m)
PANEL_HEIGHT = 0.9  # metres (wainscot)
PLANK_WIDTH = 0.25  # metres
TILE_SIZE = 0.6  # metres

# Panorama layout (R2R): 12 headings x 3 elevations; views 0-11 look down, 12-23 level, 24-35 up.
NUM_HEADINGS = 12
NUM_ELEVATIONS = 3
NUM_VIEWS = NUM_HEADINGS * NUM_ELEVATIONS
HEADING_STEP = 30.0  # degrees
ELEVATIONS_DEG = (-30.0, 0.0, 30.0)

CAMERA_HEIGHT = 1.5  # metres above the floor (Matterport tripod ~1.5 m)
CEILING_HEIGHT = 2.6
SUCCESS_RADIUS = 3.0  # metres, official R2R threshold
ANGLE_FEATURE_SIZE = 128  # EnvDrop: [sin h, cos h, sin e, cos e] tiled 32 times
NUM_LOWLEVEL_ACTIONS = 6  # R2R low-level actions: stop, forward, turn left / right, look up / down
