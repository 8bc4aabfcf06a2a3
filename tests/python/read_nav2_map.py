"""Reads a map-server map (YAML + PGM or PNG) as Nav2's map_server does, with PyYAML and
Pillow, and prints JSON: the YAML's fields, the image's size, and for each point given
(x,y in metres, map frame) its cell and the value map_server loads there (100 occupied,
0 free, -1 unknown: occ = 1 - shade, negate 0, trinary thresholds).

    read_nav2_map.py MAP.yaml [X,Y ...]
"""

import json
import math
import os
import sys

import yaml
from PIL import Image


def main():
    path = sys.argv[1]
    with open(path) as f:
        info = yaml.safe_load(f)
    image = Image.open(os.path.join(os.path.dirname(path), info["image"]))
    assert image.mode == "L", image.mode
    width, height = image.size
    res = float(info["resolution"])
    ox, oy, _yaw = (float(v) for v in info["origin"])
    pixels = image.load()

    def loaded(col, row_from_top):
        shade = pixels[col, row_from_top] / 255.0
        occ = shade if info["negate"] else 1.0 - shade
        if occ > info["occupied_thresh"]:
            return 100
        if occ < info["free_thresh"]:
            return 0
        return -1

    points = []
    for text in sys.argv[2:]:
        x, y = (float(v) for v in text.split(","))
        col = math.floor((x - ox) / res)
        row = math.floor((y - oy) / res)
        points.append({"x": x, "y": y, "col": col, "row": row, "value": loaded(col, height - 1 - row)})
    # Every cell as map_server loads it, row-major from the lower-left.
    cells = [loaded(c, height - 1 - r) for r in range(height) for c in range(width)]
    print(json.dumps({
        "yaml": info, "width": width, "height": height, "points": points, "cells": cells,
        "format": image.format,
    }))


if __name__ == "__main__":
    main()
