"""Fixtures for the sim tests: the shared public maps and writers of tiny map_server maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

SHARED_MAPS = Path(__file__).resolve().parents[2].parent / "shared" / "maps"


@pytest.fixture
def shared_maps() -> Path:
    """The folder of public maps cloned beside the repository (``../shared/maps``)."""
    assert SHARED_MAPS.is_dir(), f"expected the shared maps at {SHARED_MAPS}"
    return SHARED_MAPS


def _yaml_value(value) -> str:
    return "[" + ", ".join(repr(v) for v in value) + "]" if isinstance(value, (list, tuple)) else str(value)


@pytest.fixture
def write_map(tmp_path):
    """Write an image and its map_server YAML; returns the YAML path.

    ``pixels`` are uint8, top row first; a (rows, cols, 2|3|4) array gives LA/RGB/RGBA.
    ``fields`` override or add YAML keys; a field set to ``None`` is left out of the YAML.
    """

    def write(pixels, *, name="tiny", image_format="PGM", folder=None, **fields) -> Path:
        folder = Path(folder) if folder is not None else tmp_path
        folder.mkdir(parents=True, exist_ok=True)
        suffix = {"PGM": ".pgm", "PNG": ".png", "BMP": ".bmp"}[image_format]
        image_path = folder / f"{name}{suffix}"
        Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(
            image_path, format="PPM" if image_format == "PGM" else image_format
        )
        keys = {
            "image": image_path.name, "resolution": 0.5, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.25,
        }  # fmt: skip
        keys.update(fields)
        text = "".join(f"{k}: {_yaml_value(v)}\n" for k, v in keys.items() if v is not None)
        yaml_path = folder / f"{name}.yaml"
        yaml_path.write_text(text, encoding="utf-8")
        return yaml_path

    return write
