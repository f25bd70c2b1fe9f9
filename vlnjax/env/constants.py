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
