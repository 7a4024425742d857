# A small RGB-D CNN for CPU training (the paper's encoder ignores depth; this one uses it).
defaults:
  - /schema/encoder_small@_here_
  - _self_

name: small
resolution: 96           # input side in px (images are resized)
channels: [16, 32, 64, 128]   # one stride-2 conv-BN-ReLU stage each (96 px -> 6x6 map)
out_dim: 128             # feature size
head: flatten            # flatten (keeps where things are in the image) | avg (global pool)
dropout: 0.0
use_depth: true          # 4 channels (RGB + depth); false = RGB only
depth_scale: 0.1         # m: depth channel = (depth - median object depth) / depth_scale
depth_clip: 1.0          # clip the depth channel to +-depth_clip
depth_background: 1.0    # depth channel value outside the mask / where depth is invalid
mask_background: true    # RGB outside the object mask -> 0 (after ImageNet normalisation)
channels_last: true       # channels-last memory format: faster convs on CPU
