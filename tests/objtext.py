"""An independent, deliberately plain OBJ reader for checking the project's parser."""

from pathlib import Path

import numpy as np


def obj_vertices(path: Path) -> np.ndarray:
    rows = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                rows.append([float(x) for x in line.split()[1:4]])
    return np.array(rows)


def obj_polygon_sizes(path: Path) -> list[int]:
    with open(path) as f:
        return [len(line.split()) - 1 for line in f if line.startswith("f ")]
