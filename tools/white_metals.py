#!/usr/bin/env python3
"""Write an override layer of a shot whose metals are white (diffuseColor 1).

    white_metals.py SHOT.usda OUT.usda [--untextured]

Used by the Mitsuba cross-check: our Beckmann metal uses Schlick's Fresnel
with F0 = diffuseColor, Mitsuba's roughconductor with `material: none` has
no Fresnel; with F0 = 1 both reflect exactly the same. The new layer
sublayers the shot (so its asset paths keep resolving) and copies the stage
metadata that only a root layer carries.

`--untextured` also replaces every texture-driven diffuseColor by the
texture's own `inputs:fallback` (the colour USD gives a missing texture;
mid grey when unauthored): the Mitsuba export writes constant colours only.

Prints what it changed to stdout as one JSON object
(`{"white_metals": [SHADER, ...], "untextured": [SHADER, ...]}`) and a
readable line to stderr.
"""
import argparse
import json
import os
import sys

from pxr import Sdf, Usd, UsdShade


def texture_fallback(source_prim):
    fallback = UsdShade.Shader(source_prim).GetInput("fallback")
    value = fallback.Get() if fallback else None
    return tuple(value)[:3] if value is not None else (0.5, 0.5, 0.5)


def main(src, dst, untextured):
    src = os.path.abspath(src)
    stage = Usd.Stage.Open(src)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths.append(src)
    root = stage.GetRootLayer()
    for key in ("startTimeCode", "endTimeCode", "timeCodesPerSecond", "framesPerSecond", "upAxis", "metersPerUnit", "defaultPrim"):
        if root.HasInfo(key) if hasattr(root, "HasInfo") else key in root.pseudoRoot.ListInfoKeys():
            layer.pseudoRoot.SetInfo(key, root.pseudoRoot.GetInfo(key))
    out = Usd.Stage.Open(layer)
    changed = {"white_metals": [], "untextured": []}
    for prim in stage.Traverse():
        if not prim.IsA(UsdShade.Shader):
            continue
        shader = UsdShade.Shader(prim)
        if shader.GetIdAttr().Get() != "UsdPreviewSurface":
            continue
        metallic = shader.GetInput("metallic")
        if metallic and (metallic.Get() or 0.0) >= 0.5:
            over = UsdShade.Shader(out.OverridePrim(prim.GetPath()))
            over.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((1.0, 1.0, 1.0))
            changed["white_metals"].append(str(prim.GetPath()))
            continue
        diffuse = shader.GetInput("diffuseColor")
        if untextured and diffuse and diffuse.HasConnectedSource():
            source = diffuse.GetConnectedSource()[0].GetPrim()
            over = UsdShade.Shader(out.OverridePrim(prim.GetPath()))
            color = over.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
            # an explicit empty connection list blocks the shot's connection
            color.GetAttr().SetConnections([])
            color.Set(texture_fallback(source))
            changed["untextured"].append(str(prim.GetPath()))
    os.makedirs(os.path.dirname(os.path.abspath(dst)), exist_ok=True)
    layer.Export(dst)
    print("white metals:", ", ".join(changed["white_metals"]) or "none", file=sys.stderr)
    if untextured:
        print("untextured:", ", ".join(changed["untextured"]) or "none", file=sys.stderr)
    print(json.dumps(changed))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("shot")
    ap.add_argument("out")
    ap.add_argument("--untextured", action="store_true")
    args = ap.parse_args()
    main(args.shot, args.out, args.untextured)
