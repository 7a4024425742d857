# The reference BH8-280 URDF (frogger, MIT) read in place from the shared data: a detailed-geometry
# variant for experiments (hand=bh280_reference). Same palm frame, link names, joint map, fingers and
# sampling as hand=bh280 (inherited below); its <mimic> tags are ignored (the joint map drives every
# joint). Set surface_source: visual for the detailed (non-watertight) visual meshes on the surface;
# solids stay the collision geometry.
defaults:
  - bh280
  - _self_

name: bh280_reference
# A relative path resolves by fingan.paths.resolve (docs/conventions.md): here, the shared data folder.
urdf: assets/barrett_bh280/frogger/bh280.urdf
