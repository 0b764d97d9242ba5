#!/usr/bin/env python3
"""Copies the YCB scans the project uses from ``../shared/data/ycb/`` into
``models/meshes/ycb/`` (run once; the copies are committed, so a clone needs no data).

    python models/import_ycb.py [YCB_DIR]      (default: ../shared/data/ycb)

The YCB Object and Model Set's meshes are CC BY 4.0 (``models/meshes/ycb/LICENSE.txt``,
attribution in ``models/meshes/ycb/README.md``).  What is changed: the geometry buffer
(``.bin``) is copied byte for byte; the glTF's textures are dropped (their KTX2/Basis
images are not decoded by Drake's VTK loader, which warns on every load) and its material
is given one flat colour, the project model's (``COLOURS``); the files are renamed
``<id>.gltf`` / ``<id>.bin``.
``generate_sdf.py`` then levels, turns and centres each scan from these copies (the
objects' frames, sizes and inertias: ``egrasp_drake/systems/models.py``, ``ycb`` field).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "meshes" / "ycb"
sys.path.insert(0, str(HERE))

from generate_sdf import OBJ_COLORS, models  # noqa: E402

#: YCB id -> flat base colour (RGBA) of its copy: the project model's (generate_sdf.OBJ_COLORS)
COLOURS = {models.OBJECTS[name].ycb: OBJ_COLORS[name] for name in models.YCB_OBJECTS}


def stripped_gltf(source: dict, bin_name: str, colour) -> dict:
    """The glTF ``source`` with its images, textures, samplers and texture coordinates
    dropped and one plain material of ``colour``; the buffer renamed ``bin_name``."""
    g = {k: v for k, v in source.items() if k not in ("images", "textures", "samplers")}
    g.pop("extensionsUsed", None)
    g.pop("extensionsRequired", None)
    g["buffers"] = [dict(source["buffers"][0], uri=bin_name, name=Path(bin_name).stem)]
    g["materials"] = [
        {
            "name": "flat",
            "pbrMetallicRoughness": {
                "baseColorFactor": list(colour),
                "metallicFactor": 0,
                "roughnessFactor": 1,
            },
            "alphaMode": "OPAQUE",
            "doubleSided": False,
        }
    ]
    for mesh in g["meshes"]:
        for prim in mesh["primitives"]:
            prim["attributes"] = {
                k: v for k, v in prim["attributes"].items() if not k.startswith("TEXCOORD")
            }
            prim["material"] = 0
    return g


def main(ycb_dir: Path) -> None:
    meshes = ycb_dir / ("drake" + "_models") / "ycb" / "meshes"
    if not meshes.is_dir():
        raise SystemExit(f"no YCB meshes under {ycb_dir} (expected {meshes})")
    OUT.mkdir(parents=True, exist_ok=True)
    for ycb_id, colour in COLOURS.items():
        src = json.loads((meshes / f"{ycb_id}_textured.gltf").read_text())
        shutil.copyfile(meshes / src["buffers"][0]["uri"], OUT / f"{ycb_id}.bin")
        g = stripped_gltf(src, f"{ycb_id}.bin", colour)
        (OUT / f"{ycb_id}.gltf").write_text(json.dumps(g, indent=1) + "\n", encoding="ascii")
        print(OUT / f"{ycb_id}.gltf")
    shutil.copyfile(meshes / "LICENSE.txt", OUT / "LICENSE.txt")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parent.parent / "shared" / "data" / "ycb")
