"""v2's object words: nouns per class (any instance), kinds per class and room (one per instance), materials,
styles, details and painting subjects (one per instance, drawn by ``scene`` from a hash of the object).

A kind is what a person would call that particular object ("armchair", "bar stool", "coffee table"); it depends on
the room the object stands in. Materials, styles, details and a painting's subject are not rendered: they are the
"consistent, not grounded" words of the speaker (the same object gets the same ones in every instruction).
Colour and size are grounded (``lexicon``). No phrase here contains a colour word; a phrase may contain another
class's noun or a room word only inside a longer phrase ("desk chair", "kitchen table") that ``PHRASE_CLASS`` maps
as a whole.
"""

from __future__ import annotations

from vlnjax.env import constants as C

# Generic nouns per class, most common first.
NOUNS: dict[str, tuple[str, ...]] = {
    "chair": ("chair", "seat", "armchair", "chair seat", "seating", "sitting chair", "perch"),
    "table": ("table", "tabletop", "table top"),
    "sofa": ("couch", "sofa", "settee", "sofa set", "lounge suite", "couch set", "sofa couch"),
    "bed": ("bed", "bed frame", "bedframe", "mattress", "bedstead", "sleeping bed", "bunk"),
    "sink": ("sink", "basin", "wash basin", "washbasin"),
    "toilet": ("toilet", "commode", "toilet seat"),
    "bathtub": ("bathtub", "tub", "bath tub", "bath"),
    "fridge": ("fridge", "refrigerator", "fridge unit", "refrigerator unit", "fridge freezer unit", "ice box"),
    "stove": ("stove", "oven", "range", "cooker", "stove unit", "stove top", "oven range"),
    "counter": ("counter", "countertop", "counter top", "bar top", "work top"),
    "tv": ("tv", "television", "tv screen", "flat screen", "screen", "telly", "tv monitor", "display"),
    "lamp": ("lamp", "light", "floor lamp", "lamp stand", "lighting fixture", "lamp light", "light source"),
    "plant": ("plant", "potted plant", "houseplant", "plant pot", "greenery", "foliage", "house plant", "pot plant"),
    "desk": ("desk", "desk unit", "workspace", "work desk", "writing surface"),
    "bookshelf": ("bookshelf", "bookcase", "shelves", "book shelf", "shelf", "book shelves", "shelf unit"),
    "painting": ("painting", "picture", "artwork", "art", "art piece", "framed picture", "canvas", "piece of art",
                 "art work", "wall hanging", "framed art", "image"),
    "piano": ("piano",),
    "rug": ("rug", "carpet", "area rug", "mat", "floor rug", "floor covering"),
    "cabinet": ("cabinet", "cupboard", "storage cabinet", "cabinet unit", "cupboard unit", "storage cupboard",
                "storage piece"),
    "mirror": ("mirror", "wall mirror", "mirror glass", "reflective glass", "mirror frame"),
    "bench": ("bench", "bench seat", "bench seating", "seating bench", "sitting bench"),
}
# One kind per instance: {room category or "*": ((kind, weight), ...)}; "" = the generic noun only.
KINDS: dict[str, dict[str, tuple[tuple[str, float], ...]]] = {
    "chair": {
        "kitchen": (("", 2), ("kitchen chair", 1), ("bar stool", 1), ("stool", 1), ("high chair", 0.2)),
        "dining room": (("", 2), ("dining chair", 2), ("upholstered chair", 0.5), ("high back chair", 0.4)),
        "office": (("", 1), ("office chair", 2), ("desk chair", 1.5), ("swivel chair", 1), ("rolling chair", 0.5),
                   ("computer chair", 0.5)),
        "living room": (("", 2), ("armchair", 2), ("recliner", 1), ("accent chair", 0.6), ("easy chair", 0.4),
                        ("lounge chair", 0.5), ("wingback chair", 0.4), ("club chair", 0.3), ("rocking chair", 0.4),
                        ("bean bag", 0.2), ("side chair", 0.3)),
        "bedroom": (("", 2), ("armchair", 1), ("rocking chair", 0.6), ("vanity chair", 0.4), ("reading chair", 0.5)),
        "outdoors": (("", 1), ("patio chair", 1.5), ("lawn chair", 1), ("deck chair", 0.8), ("folding chair", 0.5),
                     ("adirondack chair", 0.4), ("lounger", 0.4), ("rocker", 0.3)),
        "*": (("", 3), ("folding chair", 0.5), ("stool", 0.5), ("side chair", 0.5), ("dining chair", 0.3)),
    },
    "table": {
        "living room": (("coffee table", 3), ("", 1), ("end table", 1), ("side table", 1), ("console table", 0.4)),
        "dining room": (("dining table", 3), ("", 2), ("dinner table", 1), ("banquet table", 0.2)),
        "kitchen": (("kitchen table", 2), ("", 2), ("breakfast table", 1), ("island table", 0.3)),
        "outdoors": (("patio table", 2), ("", 1), ("picnic table", 1), ("garden table", 0.6)),
        "*": (("", 3), ("side table", 1), ("work table", 0.4), ("card table", 0.3),
              ("console table", 0.4)),
    },
    "sofa": {"*": (("", 4), ("loveseat", 1), ("sectional", 0.8), ("futon", 0.3), ("chesterfield", 0.2),
                   ("sleeper sofa", 0.3), ("daybed", 0.2), ("chaise lounge", 0.3))},
    "bed": {"*": (("", 4), ("double bed", 1), ("queen bed", 0.7), ("king bed", 0.5), ("single bed", 0.5),
                  ("twin bed", 0.4), ("bunk bed", 0.2), ("canopy bed", 0.2), ("four poster bed", 0.2))},
    "sink": {"bathroom": (("", 2), ("bathroom sink", 1), ("vanity", 1), ("washbasin", 0.5), ("pedestal sink", 0.4),
                          ("double sink", 0.3)),
             "*": (("", 3), ("kitchen sink", 1.5), ("double sink", 0.4), ("farmhouse sink", 0.3))},
    "toilet": {"*": (("", 1),)},
    "bathtub": {"*": (("", 3), ("clawfoot tub", 0.5), ("jacuzzi", 0.4), ("soaking tub", 0.4), ("whirlpool tub", 0.2))},
    "fridge": {"*": (("", 3), ("refrigerator freezer", 0.3), ("double door fridge", 0.4), ("mini fridge", 0.2))},
    "stove": {"*": (("", 3), ("cooktop", 0.5), ("stovetop", 0.5), ("gas stove", 0.5), ("electric range", 0.3))},
    "counter": {"kitchen": (("", 3), ("kitchen island", 2), ("island", 1), ("breakfast bar", 1), ("bar", 0.5)),
                "*": (("", 3), ("bar", 1))},
    "tv": {"*": (("", 3), ("flat screen tv", 1), ("monitor", 0.3), ("plasma screen", 0.2))},
    "lamp": {"*": (("", 3), ("floor lamp", 1.5), ("standing lamp", 1), ("lamp post", 0.2), ("torchiere", 0.1))},
    "plant": {
        "outdoors": (("", 2), ("bush", 1), ("shrub", 1), ("potted tree", 0.5), ("planter", 1), ("flower pot", 0.5)),
        "*": (("", 3), ("fern", 0.6), ("palm", 0.5), ("ficus", 0.4), ("cactus", 0.4), ("succulent", 0.3),
              ("bonsai", 0.2), ("orchid", 0.3), ("bamboo plant", 0.2), ("flower pot", 0.5), ("potted palm", 0.3),
              ("rubber plant", 0.15), ("snake plant", 0.15), ("peace lily", 0.1), ("monstera", 0.1)),
    },
    "desk": {"*": (("", 3), ("writing desk", 0.8), ("computer desk", 1), ("work desk", 0.5), ("workstation", 0.3),
                   ("standing desk", 0.2), ("secretary desk", 0.1), ("roll top desk", 0.1))},
    "bookshelf": {"*": (("", 3), ("shelving unit", 0.6), ("book case", 0.3), ("wall of books", 0.2), ("bookcase unit", 0.2))},
    "painting": {"*": (("", 4), ("portrait", 0.6), ("print", 0.5), ("poster", 0.4), ("photograph", 0.5), ("photo", 0.5),
                       ("landscape", 0.4), ("wall art", 0.3), ("drawing", 0.3), ("watercolor", 0.2), ("mural", 0.1))},
    "piano": {"*": (("", 3), ("grand piano", 1.5), ("upright piano", 1), ("baby grand", 0.5), ("keyboard", 0.3))},
    "rug": {"hallway": (("", 2), ("runner", 2), ("hall runner", 0.5)),
            "lobby": (("", 2), ("doormat", 1), ("welcome mat", 0.5)),
            "bathroom": (("", 1), ("bath mat", 1)),
            "*": (("", 3), ("area rug", 1), ("throw rug", 0.5), ("oriental rug", 0.4), ("persian rug", 0.3),
                  ("shag rug", 0.3), ("braided rug", 0.2))},
    "cabinet": {
        "bedroom": (("", 1), ("dresser", 2), ("chest of drawers", 1), ("wardrobe", 1), ("armoire", 0.5),
                    ("nightstand", 1), ("night stand", 0.3), ("bedside table", 0.6)),
        "dining room": (("", 1), ("sideboard", 1.5), ("buffet", 1), ("china cabinet", 1), ("hutch", 0.6),
                        ("credenza", 0.4)),
        "bathroom": (("", 2), ("vanity cabinet", 1), ("medicine cabinet", 0.5), ("linen cabinet", 0.4)),
        "office": (("", 1), ("filing cabinet", 2), ("file cabinet", 1), ("credenza", 0.4)),
        "living room": (("", 1), ("tv stand", 1), ("entertainment center", 0.6), ("console", 0.5), ("sideboard", 0.5)),
        "*": (("", 3), ("dresser", 0.5), ("storage cabinet", 1), ("chest", 0.5), ("locker", 0.2), ("trunk", 0.2)),
    },
    "mirror": {"bathroom": (("", 2), ("bathroom mirror", 1), ("vanity mirror", 1)),
               "*": (("", 3), ("wall mirror", 1), ("full length mirror", 0.6), ("round mirror", 0.5),
                     ("vanity mirror", 0.2))},
    "bench": {"outdoors": (("", 2), ("garden bench", 1), ("park bench", 1), ("picnic bench", 0.4)),
              "*": (("", 3), ("ottoman", 1), ("footstool", 0.4), ("hall bench", 0.4), ("storage bench", 0.4),
                    ("pew", 0.1))},
}

# Rarer kinds (the long tail), each with weight 0.3, appended to the room's list (or "*").
_RARE_KINDS = {
    "chair": {"kitchen": "counter stool|barstool|breakfast chair|kitchen stool|swivel stool",
              "dining room": "dining room chair|carver chair|ladder back chair|parsons chair|captain chair|windsor chair",
              "office": "task chair|executive chair|ergonomic chair|drafting chair|conference chair|leather desk chair",
              "living room": "slipper chair|papasan chair|egg chair|barrel chair|reclining chair|glider|butterfly chair|"
                             "tub chair|occasional chair|armless chair|lounger chair|massage chair|chaise chair",
              "bedroom": "boudoir chair|nursing chair|glider chair|corner chair",
              "outdoors": "sun lounger|bistro chair|garden chair|camp chair|sling chair|porch rocker",
              "*": "step stool|wooden stool|spindle chair|bentwood chair|dining side chair|accent seat"},
    "table": {"living room": "cocktail table|accent table|nesting table|tea table|lamp table|sofa table",
              "dining room": "dining room table|pedestal table|trestle table|drop leaf table|harvest table|long table",
              "kitchen": "bistro table|pub table|butcher block table|breakfast nook table",
              "outdoors": "bistro table|garden side table|outdoor table|patio dining table",
              "*": "writing table|game table|hall table|occasional table|gateleg table|folding table|sewing table|"
                   "craft table|work bench table|round table"},
    "sofa": {"*": "sectional sofa|l shaped couch|divan|davenport|sofa bed|pull out couch|two seater|three seater|"
                  "camelback sofa|tuxedo sofa|modular sofa|lawson sofa|love seat|sleeper couch|corner sofa"},
    "bed": {"*": "full bed|california king bed|platform bed|sleigh bed|trundle bed|murphy bed|water bed|loft bed|"
                 "guest bed|king size bed|queen size bed|four poster|poster bed|double size bed|cot"},
    "sink": {"bathroom": "vessel sink|undermount sink|wash basin|hand basin|washstand|vanity sink|corner sink",
             "*": "utility sink|prep sink|deep sink|apron sink|bar sink"},
    "toilet": {"*": "toilet bowl|wall hung toilet|bidet|low flush toilet"},
    "bathtub": {"*": "garden tub|alcove tub|freestanding tub|corner tub|spa tub|tub shower|bath and shower|slipper tub"},
    "fridge": {"*": "fridge freezer|side by side fridge|french door fridge|wine fridge|beverage cooler|icebox|freezer|"
                    "upright freezer|chest freezer"},
    "stove": {"*": "oven range|cooker|gas range|range cooker|double oven|hob|griddle|cooking range|wood stove|"
                   "kitchen range"},
    "counter": {"kitchen": "island counter|peninsula|work surface|worktop|kitchen counter|prep island|center island",
                "*": "bar counter|serving counter|wet bar|counter space"},
    "tv": {"*": "flatscreen|tv set|television set|smart tv|lcd tv|led tv|projector screen|widescreen tv|plasma tv"},
    "lamp": {"*": "arc lamp|reading lamp|tripod lamp|pharmacy lamp|torch lamp|uplighter|light fixture|light stand|"
                  "lantern|standing light|floor light|pole lamp"},
    "plant": {"outdoors": "hedge|rose bush|flower bed|tree|small tree|palm tree|potted shrub|planter box|urn|topiary|"
                          "evergreen|lemon tree|fig tree",
              "*": "fiddle leaf fig|dracaena|yucca|aloe|jade plant|philodendron|pothos|spider plant|ivy|begonia|"
                   "geranium|hydrangea|azalea|lavender|rosemary|herb pot|boxwood|bird of paradise|areca palm|"
                   "norfolk pine|agave|hibiscus|camellia|money tree|umbrella plant|croton|calathea|zz plant|"
                   "christmas cactus|aloe vera|air plant|potted fern|potted tree|indoor tree|peace plant|cast iron plant"},
    "desk": {"*": "vanity desk|executive desk|corner desk|secretary|student desk|drafting desk|l shaped desk|"
                  "partners desk|computer table|writing bureau|office desk|study desk"},
    "bookshelf": {"*": "library shelves|book stand|etagere|display shelf|wall unit|cubby shelf|ladder shelf|"
                       "barrister bookcase|media shelf|shelving|book rack|open shelving|bookcases"},
    "painting": {"*": "oil painting|framed print|art print|canvas print|sketch|lithograph|tapestry|collage|triptych|"
                      "still life|seascape|family photo|wedding photo|etching|pastel|illustration|map|chart|"
                      "framed photo|framed poster|picture frame|artwork piece"},
    "piano": {"*": "piano keyboard|electric piano|spinet|player piano|harpsichord|digital piano|concert grand"},
    "rug": {"*": "shag carpet|kilim|floor mat|rug runner|sheepskin rug|jute rug|round rug|carpet runner|hall carpet|"
                 "rag rug|hooked rug|sisal rug|fur rug|animal skin rug"},
    "cabinet": {"bedroom": "lowboy|highboy|tallboy|chiffonier|cedar chest|hope chest|blanket chest|vanity dresser|"
                           "bedside cabinet|night table",
                "dining room": "curio cabinet|display cabinet|bar cabinet|liquor cabinet|server|welsh dresser",
                "*": "console cabinet|shoe cabinet|storage unit|side cabinet|file drawer|media cabinet|tv cabinet|"
                     "kitchen cabinet|pantry cabinet|bathroom cabinet|vanity unit|cubbies|bureau|chest of drawers|"
                     "apothecary cabinet|cabinetry"},
    "mirror": {"*": "looking glass|floor mirror|cheval mirror|dressing mirror|gilt mirror|sunburst mirror|mirror panel|"
                    "hall mirror|mirrored panel|wall hung mirror"},
    "bench": {"*": "pouf|hassock|settee bench|piano bench|banquette|entry bench|deacon bench|garden seat|storage ottoman|"
                   "tufted bench|shoe bench|footrest|bench ottoman|mudroom bench|long bench|backless bench"},
}
for _c, _rooms in _RARE_KINDS.items():
    for _r, _names in _rooms.items():
        KINDS[_c][_r] = KINDS[_c].get(_r, KINDS[_c]["*"]) + tuple((n, 0.3) for n in _names.split("|"))

# Materials per class (one per instance, or none).
MATERIALS: dict[str, tuple[str, ...]] = {
    "chair": ("wooden", "wood", "leather", "metal", "plastic", "wicker", "upholstered", "velvet", "fabric", "padded",
              "cushioned", "rattan", "oak", "steel", "tufted", "suede", "mesh"),
    "table": ("wooden", "wood", "glass", "marble", "metal", "oak", "pine", "glass topped", "granite", "teak",
              "walnut", "maple", "cherry wood", "stone", "iron", "acrylic", "bamboo"),
    "sofa": ("leather", "fabric", "velvet", "upholstered", "suede", "microfiber", "cushioned", "tufted", "linen",
             "corduroy", "faux leather", "plush"),
    "bed": ("wooden", "metal", "iron", "upholstered", "brass", "oak", "pine", "wrought iron"),
    "sink": ("porcelain", "ceramic", "stainless steel", "marble", "stone", "granite", "copper"),
    "toilet": ("porcelain", "ceramic"),
    "bathtub": ("porcelain", "enamel", "acrylic", "cast iron", "marble", "ceramic"),
    "fridge": ("stainless steel", "steel", "metal", "chrome"),
    "stove": ("stainless steel", "gas", "electric", "steel", "cast iron", "enamel"),
    "counter": ("marble", "granite", "wooden", "stone", "quartz", "tiled", "butcher block", "concrete", "laminate"),
    "tv": ("flat", "wall mounted", "widescreen", "thin", "plasma", "curved"),
    "lamp": ("metal", "brass", "chrome", "wooden", "glass", "ceramic", "bronze", "iron", "copper"),
    "plant": ("leafy", "potted", "bushy", "flowering", "tropical", "fake", "artificial", "hanging", "spiky"),
    "desk": ("wooden", "wood", "metal", "glass", "oak", "mahogany", "pine", "walnut", "steel", "cherry wood"),
    "bookshelf": ("wooden", "wood", "metal", "built in", "oak", "pine", "glass", "steel"),
    "painting": ("framed", "oil", "abstract", "modern", "colorful", "framed oil", "gilt framed",
                 "vintage", "classic"),
    "piano": ("wooden", "polished", "lacquered", "glossy", "antique", "electric", "old"),
    "rug": ("woven", "shaggy", "wool", "striped", "patterned", "fluffy", "plush", "round", "checkered", "floral",
            "braided", "knitted", "oriental", "cotton"),
    "cabinet": ("wooden", "wood", "metal", "glass fronted", "oak", "pine", "lacquered", "painted",
                "mahogany", "walnut", "antique"),
    "mirror": ("framed", "round", "gilded", "ornate", "frameless", "beveled", "full length",
               "antique", "decorative"),
    "bench": ("wooden", "wood", "stone", "metal", "padded", "upholstered", "wrought iron", "leather", "cushioned",
              "teak"),
}
# General styles (one per instance, or none). Not sizes: sizes are grounded.
STYLES = ("modern", "antique", "vintage", "old", "new", "rustic", "classic", "traditional", "contemporary", "ornate",
          "simple", "plain", "sleek", "fancy", "old fashioned", "retro", "industrial", "elegant", "minimalist",
          "colonial", "victorian", "mid century", "handmade", "shabby", "weathered", "worn", "polished", "sturdy",
          "delicate", "chunky", "rounded", "curved", "deco", "scandinavian",
          "farmhouse", "baroque", "quaint", "funky", "georgian", "edwardian", "regency", "tudor", "gothic",
          "nouveau", "bohemian", "coastal", "tropical", "japanese", "oriental", "french", "italian", "english",
          "mission style", "shaker", "craftsman", "country", "cottage style", "modernist", "futuristic", "space age",
          "vintage looking", "distressed", "rugged", "refined", "glamorous", "luxurious", "cheap looking", "sleek modern",
          "old world", "eclectic", "whimsical", "streamlined", "angular", "low profile", "high backed")
STYLE_CLASSES = ("chair", "table", "sofa", "bed", "desk", "bookshelf", "piano", "cabinet", "mirror", "bench", "lamp")

# Details said after the noun ("a couch with throw pillows"); one per instance, or none.
DETAILS: dict[str, tuple[str, ...]] = {
    "chair": ("with armrests", "with cushions", "with a high back", "with wheels", "with a pillow on it",
              "with a blanket on it", "with arms", "with a padded back", "with curved legs"),
    "table": ("with a vase on it", "with flowers on it", "with books on it", "with a bowl on it",
              "with magazines on it", "with candles on it", "with a centerpiece", "with a tablecloth", "with a glass top",
              "with four legs", "with a plate of fruit on it"),
    "sofa": ("with pillows", "with throw pillows", "with cushions", "with a blanket on it", "with a throw over it",
             "with a few pillows", "with pillows on it"),
    "bed": ("with pillows", "with a headboard", "with a quilt", "with a canopy", "with lots of pillows",
            "with a comforter", "with a bedspread", "with a blanket", "with a duvet"),
    "desk": ("with a computer on it", "with a laptop", "with papers on it", "with a pen holder",
             "with drawers", "with a typewriter", "with books on it"),
    "bookshelf": ("full of books", "filled with books", "with books", "with books and trinkets", "with knick knacks",
                  "lined with books", "crammed with books", "with ornaments"),
    "painting": (),
    "piano": ("with sheet music", "with its lid open", "with candles on top", "with a metronome on it"),
    "lamp": ("with a shade", "with a round shade", "with a fabric shade", "with a curved neck", "with a pleated shade"),
    "plant": ("in a pot", "in a clay pot", "in a ceramic pot", "in a basket", "with broad leaves", "with thin leaves",
              "in a wicker basket", "with flowers"),
    "cabinet": ("with drawers", "with glass doors", "with knobs", "with handles", "with a vase on top",
                "with a clock on top", "with a radio on top", "with dishes inside"),
    "mirror": ("on the wall", "hanging on the wall", "with a frame", "with a wooden frame", "with bulbs around it"),
    "bench": ("with cushions", "with a cushion", "with a pillow", "with a backrest", "with storage underneath"),
    "rug": ("on the floor", "in the middle of the floor", "with a pattern", "with tassels", "with fringe"),
    "fridge": ("with magnets on it", "with notes on it", "with an ice maker", "with two doors", "with a water dispenser"),
    "stove": ("with a hood", "with pots on it", "with a kettle on it", "with four burners", "with a pan on it"),
    "counter": ("with a fruit bowl", "with a coffee maker", "with appliances on it", "with a microwave"),
    "tv": ("on the wall", "mounted on the wall", "on a stand", "with speakers"),
    "sink": ("with a faucet", "with a towel next to it", "with a soap dispenser"),
    "toilet": ("with its lid down", "with the lid up", "with a roll of paper next to it"),
    "bathtub": ("with a shower curtain", "with a shower", "with jets", "with towels on it", "with claw feet"),
}
_RARE_MATERIALS = {
    "chair": "bamboo|chrome|walnut|teak|cane|acrylic|molded plastic|bentwood|cast iron|aluminum|cane seated",
    "table": "lacquered|reclaimed wood|driftwood|zinc|copper|brass|tile topped|mosaic|chrome|wrought iron|travertine",
    "sofa": "chenille|tweed|leatherette|denim|wool|silk|damask|brocade|boucle|quilted|button tufted",
    "bed": "canopied|carved|padded|leather|rattan|bamboo|cherry",
    "sink": "glass|concrete|cast iron|enamel|fireclay|stainless",
    "counter": "soapstone|terrazzo|limestone|travertine|stainless|marble topped|wood topped|formica",
    "lamp": "nickel|rattan|paper|porcelain|crystal|alabaster|marble|wicker|antique brass|chrome plated",
    "cabinet": "cherry|maple|teak|birch|cedar|rosewood|veneered|lacquer|distressed|whitewashed|carved",
    "rug": "silk|jute|sisal|sheepskin|hand woven|hooked|faux fur|flat woven|tufted|persian",
    "bench": "wicker|rattan|cedar|bamboo|concrete|marble|pine|oak|granite|tufted",
    "desk": "teak|maple|birch|lacquered|leather topped|glass topped|bamboo",
    "bookshelf": "walnut|maple|birch|cherry|mahogany|bamboo|reclaimed wood|lacquered",
    "piano": "ebonized|inlaid|carved|satin finished|walnut",
    "mirror": "brass framed|wood framed|metal framed|mosaic|venetian|carved",
    "plant": "variegated|drooping|climbing|trailing|blooming|lush|overgrown|wilting|thriving",
    "tv": "mounted|wall hung|ultra thin|high definition",
    "bathtub": "jetted|sunken|freestanding|claw footed|deep",
    "stove": "six burner|four burner|induction|professional|vintage enamel",
    "fridge": "double door|built in|slimline|retro|industrial",
    "painting": "acrylic|impressionist|pencil sketched|hand painted|realistic|surreal|cubist|expressionist",
}
for _c, _names in _RARE_MATERIALS.items():
    MATERIALS[_c] = MATERIALS.get(_c, ()) + tuple(_names.split("|"))

_RARE_DETAILS = {
    "chair": "with a cushion on the seat|with a throw blanket|with a woven seat|with a slatted back|with tassels|"
             "with a leg rest|with casters|with a seat pad|with studded trim|with a ruffled skirt|with a jacket on it|"
             "with a cardigan draped over it|with a hat on it",
    "table": "with a chess board on it|with a jigsaw puzzle on it|with a teapot on it|with a candelabra|"
             "with a bowl of apples|with a cloth across it|with placemats|with a basket on it|with a sculpture on it|"
             "with a laptop on it|with a board game on it|with napkins on it|with glasses on it|with a newspaper on it|"
             "with coasters on it|with a remote on it|with a telephone on it|with keys on it|with mail on it",
    "sofa": "with a knitted throw|with a quilt draped over it|with a teddy bear on it|with a folded blanket|"
            "with bolster pillows|with striped cushions|with a cat sleeping on it|with a newspaper on it|"
            "with a remote on it|with an afghan on it|with scatter cushions|with decorative pillows",
    "bed": "with a patchwork quilt|with a bed skirt|with stuffed animals on it|with a mosquito net|"
           "with an iron headboard|with an upholstered headboard|with a folded towel on it|with a suitcase on it|"
           "with a throw at the foot|with satin sheets|with flannel sheets|with crisp sheets|with a tufted headboard",
    "desk": "with a globe on it|with a calculator|with a stack of files|with a phone on it|with a pull out tray|"
            "with notebooks on it|with a mug on it|with a printer on it|with pens on it|with a blotter",
    "bookshelf": "with encyclopedias|with paperbacks|with vinyl records|with trophies|with figurines|with baskets|"
                 "with board games|with binders|with keepsakes|with a globe on top|with candles|with souvenirs",
    "lamp": "with a fringed shade|with a glass shade|with a paper shade|with a drum shade|with a brass base|"
            "with a ceramic base|with a tripod base|with a switch on the cord|with a bulb showing",
    "plant": "in a terracotta pot|in a woven basket|in a glazed pot|in a brass pot|on a stand|on a plant stand|"
             "with glossy leaves|with heart shaped leaves|with spiky leaves|with drooping fronds|with blossoms|"
             "with new buds|with berries|in a hanging basket|in a wooden box",
    "cabinet": "with brass handles|with glass knobs|with louvered doors|with carved doors|with a marble top|"
               "with plates inside|with a clock on it|with trophies on it|"
               "with a vase of dried flowers|with keys in the locks|with sliding doors|with open compartments",
    "mirror": "with a carved frame|with a gilded frame|with a bevelled edge|with a mosaic frame|with a rope frame|"
              "with a ledge below it|with hooks below it|with a clock beside it",
    "bench": "with a sheepskin throw|with baskets underneath|with shoes underneath|with a coat on it|"
             "with a folded blanket|with a bag on it|with a tufted top|with wrought iron legs|with carved legs",
    "rug": "with a geometric design|with a medallion design|with a border|with stripes|with a zigzag pattern|"
           "with a paisley pattern|with frayed edges|with a floral border|with a diamond pattern",
    "fridge": "with a calendar on it|with a calendar page on it|with a water filter|with a magnet collection|"
              "with a shopping list on it|with a freezer drawer",
    "stove": "with a copper kettle|with a frying pan on it|with a tea kettle|with a pot of soup|with an extractor fan|"
             "with control knobs|with a griddle plate|with a splashback",
    "counter": "with a cutting board|with a knife block|with a toaster|with a blender|with a bread box|"
               "with a spice rack|with a cookbook on it|with a bowl of lemons|with canisters",
    "tv": "with a soundbar|with a video game system|with a cable box|with a dvd player|with a blank screen|"
          "with the screen off|with a sports game on",
    "sink": "with a towel rack|with a chrome faucet|with a brass tap|with a soap dish|with toothbrushes|"
            "with a drying rack|with dishes in it|with a sponge|with a dish rack",
    "toilet": "with a fluffy cover|with a magazine rack|with a plunger beside it|with a brush beside it|"
              "with a spare roll",
    "bathtub": "with bubble bath|with a rubber duck|with bath salts|with a tub caddy|with a glass panel|"
               "with a handheld shower|with a bath pillow",
    "piano": "with a candelabra|with a metronome|with ornaments on top|with a lace doily|"
             "with a vase on it|with music books",
    "painting": "",
}
for _c, _names in _RARE_DETAILS.items():
    if _names:
        DETAILS[_c] = DETAILS.get(_c, ()) + tuple(_names.split("|"))

# A painting's subject, after the noun ("a painting of a lighthouse").
SUBJECTS = ("a ship", "a sailboat", "a lighthouse", "a horse", "horses", "a dog", "a cat", "a bird", "birds", "a woman",
            "a man", "a girl", "a boy", "a couple", "a family", "fruit", "apples", "sunflowers", "roses", "a bouquet",
            "a forest", "mountains", "a mountain", "a waterfall", "a lake", "the ocean", "the sea", "a beach", "a sunset",
            "a city", "a skyline", "a bridge", "a village", "a castle", "a church", "a windmill", "a field", "a harbor",
            "boats", "the moon", "stars", "clouds", "a river", "a desert", "cliffs", "an elephant", "a lion", "a tiger",
            "a deer", "fish", "a dancer", "a ballerina", "a musician", "a violin", "a guitar", "a cityscape",
            "a countryside", "a farm", "a barn", "a cottage", "a vineyard", "a meadow", "a valley", "a lagoon",
            "a storm", "a snowy scene", "a winter scene", "an old man", "an old woman", "a king", "a queen",
            "a soldier", "a saint", "an angel", "a child", "children", "a baby", "a cow", "cows", "sheep", "a rooster",
            "an owl", "a parrot", "a peacock", "butterflies", "tulips", "irises", "daisies", "a pastoral scene", "a train",
            "a car", "a bicycle", "an airplane", "a lady", "a gentleman", "a face", "shapes", "circles", "lines",
            "squares", "a geometric pattern", "a swirl", "waves", "a canyon", "a glacier", "a volcano", "a jungle",
            "a harbour", "a fishing village", "a market", "a street", "a cafe", "a tea party", "a picnic",
            "a wedding", "a horse race", "a hunting scene", "a battle", "a ship at sea", "a shipwreck", "a seagull",
            "an eagle", "a hawk", "a swan", "ducks", "geese", "a fox", "a wolf", "a bear", "a rabbit", "a squirrel",
            "a giraffe", "a zebra", "a whale", "a dolphin", "an octopus", "a turtle", "a frog", "a lobster",
            "lemons", "oranges", "pears", "grapes", "a basket of fruit", "a teapot", "a bottle", "wine glasses",
            "a clock", "a skull", "a candle", "books", "a violinist", "a pianist", "a singer", "jazz musicians",
            "a boxer", "a jockey", "a sailor", "a fisherman", "a farmer", "a shepherd", "a nun", "a monk",
            "a knight", "a princess", "a prince", "a mermaid", "a unicorn", "a dragon", "a galaxy", "the planets",
            "a rainbow", "a thunderstorm", "fog", "a misty morning", "autumn leaves", "cherry blossoms", "a pond",
            "water lilies", "a bamboo forest", "a rice field", "a pagoda", "a temple", "a pyramid", "the desert",
            "an oasis", "camels", "an old town", "a cathedral", "a tower", "a skyscraper", "the city at night",
            "fireworks", "a carnival", "a circus", "clowns", "a train station", "a steam engine", "an old car",
            "a motorcycle", "a hot air balloon", "a sailing ship", "a rowboat", "a canoe", "a pier", "a dock",
            "a mill", "a covered bridge", "a stone wall", "a fence", "a gate", "a path", "a road", "hills",
            "rolling hills", "a mountain lake", "snowy peaks", "an iceberg", "penguins", "polar bears", "a tundra",
            "a prairie", "cattle", "a ranch", "cowboys", "a saloon", "a lighthouse at dusk", "the aurora")
# More subjects (the long tail of what hangs on walls).
SUBJECTS += tuple("""an antelope|a moose|a buffalo|a kangaroo|a koala|a panda|a gorilla|a monkey|a chimpanzee|a leopard|
a cheetah|a jaguar|a panther|a hippo|a rhino|a camel|a llama|an alpaca|a donkey|a mule|a goat|a pig|a hen|chickens|
a duck|a pelican|a flamingo|a heron|a crane|a stork|a hummingbird|a robin|a sparrow|a crow|a raven|a magpie|a finch|
a kingfisher|a falcon|a vulture|a bat|a hedgehog|a badger|an otter|a beaver|a seal|a walrus|a shark|a jellyfish|
a seahorse|a starfish|a crab|coral|seashells|a snail|a beetle|a dragonfly|a bee|honeybees|a spider web|a lizard|
a snake|a crocodile|an iguana|a dinosaur|a phoenix|a griffin|a centaur|a fairy|a wizard|a witch|an elf|a troll|
a pirate|a pirate ship|a viking ship|a gondola|venice|paris|london|rome|new york|tokyo|an english village|a harbor town|
a lakeside cabin|a log cabin|a farmhouse|a chapel|a monastery|a lighthouse on a cliff|a ruined abbey|an aqueduct|
a colosseum|an arch|a fountain|a town square|a bazaar|a street market|a sidewalk cafe|a bakery|a bookshop|a bookstall|
a museum|a theater|an opera house|a concert|a symphony|an orchestra|a drummer|a trumpeter|a saxophone|a cello|a harp|
a flute|an accordion|a banjo|a ukulele|dancers|a tango|a waltz|a masquerade|a ball|a feast|a banquet|a dinner party|
a card game|a chess match|a tennis match|a football game|a baseball game|a golfer|a cyclist|a sprinter|a swimmer|
a surfer|a skier|a skater|a sledge|a snowman|a sleigh|reindeer|a yule log|pumpkins|a harvest|wheat fields|
corn fields|a vineyard at sunset|orchards|heather fields|poppies|a poppy field|a tulip field|a rose arbor|
a labyrinth|a greenhouse|a windmill at dawn|a water mill|a bridge at night|a railway|a tram|a bus|a taxi|a truck|
a tractor|a horse and cart|a carriage|a stagecoach|a hot rod|a race car|a sports car|a submarine|a rocket|
an astronaut|a lunar eclipse|saturn|jupiter|mars|a comet|a nebula|constellations|a sunrise|a sunset over water|
a stormy sea|a calm sea|a frozen lake|a waterfall in a jungle|a rainforest|a savanna|sand dunes|a salt flat|
a cave|a grotto|a geyser|hot springs|a crater|a mesa|a butte|a fjord|an archipelago|a reef|a tide pool|a cove|
a bay|a marina|sailboats at anchor|a regatta|a yacht|a ferry|a steamboat|a paddle steamer|an ocean liner|
a fishing boat|fishermen|a net|a catch of fish|an old sailor|a sea captain|a mermaid on a rock|a lighthouse keeper|
a noblewoman|a nobleman|a general|an emperor|a queen on a throne|a court|a knight on horseback|
a joust|a tournament|a castle on a hill|a fortress|a palace|a mansion|a villa|a country estate|a thatched cottage|
a country lane|a winding road|a dirt road|a foggy road|a city street in the rain|umbrellas|a crowd|a parade|
a festival|candles in a window|torches|kites|balloons|bubbles|a carousel|a ferris wheel|a roller coaster|a fairground|
a zoo|an aquarium|a farmyard|a stable|a barnyard|sheepdogs|a shepherd and flock|a goatherd|a milkmaid|
a washerwoman|a blacksmith|a potter|a weaver|a baker|a chef|a waiter|a barista|a gardener|a painter at work|
a sculptor|a photographer|a writer|a poet|a scholar|a teacher|a student|schoolchildren|a classroom|a family dinner|
grandparents|a mother and child|twins|siblings|friends|lovers|a kiss|a hug|a handshake|a smile|a laugh|a tear|
a hand|hands|an eye|eyes|lips|a profile|a silhouette|shadows|sunbeams|reflections|a still pond|ripples""".replace("\n", "").split("|"))
SUBJECT_NOUNS = ("painting", "picture", "portrait", "print", "poster", "photograph", "photo", "drawing", "watercolor",
                 "canvas", "mural", "artwork", "oil painting", "framed print", "art print", "canvas print", "sketch",
                 "lithograph", "tapestry", "etching", "pastel", "illustration", "framed photo", "framed poster",
                 "framed picture")


def object_phrases() -> list[str]:
    out = []
    for c in C.OBJECT_CLASSES:
        out.extend(NOUNS[c])
        for opts in KINDS[c].values():
            out.extend(k for k, _ in opts if k)
        out.extend(MATERIALS.get(c, ()))
        out.extend(DETAILS.get(c, ()))
    return out + list(STYLES) + list(SUBJECTS)


def _phrase_class() -> dict[str, int]:
    """Noun phrase (a generic noun or a kind) -> object class index; each phrase names one class only."""
    out: dict[str, int] = {}
    for c in C.OBJECT_CLASSES:
        i = C.OBJECT_INDEX[c]
        for p in list(NOUNS[c]) + [k for opts in KINDS[c].values() for k, _ in opts if k]:
            if out.setdefault(p, i) != i:
                raise AssertionError(f"object phrase {p!r} names two classes")
    return out


PHRASE_CLASS = _phrase_class()
