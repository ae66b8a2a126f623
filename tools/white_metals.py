#!/usr/bin/env python3
"""Write an override layer of a shot whose metals are white (diffuseColor 1).

    white_metals.py SHOT.usda OUT.usda

Used by the Mitsuba cross-check: our Beckmann metal uses Schlick's Fresnel
with F0 = diffuseColor, Mitsuba's roughconductor with `material: none` has
no Fresnel; with F0 = 1 both reflect exactly the same. The new layer
sublayers the shot (so its asset paths keep resolving) and copies the stage
metadata that only a root layer carries.
"""
import os
import sys

from pxr import Sdf, Usd, UsdShade


def main(src, dst):
    src = os.path.abspath(src)
    stage = Usd.Stage.Open(src)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths.append(src)
    root = stage.GetRootLayer()
    for key in ("startTimeCode", "endTimeCode", "timeCodesPerSecond", "framesPerSecond", "upAxis", "metersPerUnit", "defaultPrim"):
        if root.HasInfo(key) if hasattr(root, "HasInfo") else key in root.pseudoRoot.ListInfoKeys():
            layer.pseudoRoot.SetInfo(key, root.pseudoRoot.GetInfo(key))
    out = Usd.Stage.Open(layer)
    changed = []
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
            changed.append(str(prim.GetPath()))
    os.makedirs(os.path.dirname(os.path.abspath(dst)), exist_ok=True)
    layer.Export(dst)
    print("white metals:", ", ".join(changed) or "none", file=sys.stderr)


if __name__ == "__main__":
    main(*sys.argv[1:3])
