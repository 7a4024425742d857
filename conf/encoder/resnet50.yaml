# The paper's image encoder: ImageNet ResNet-50 on 256x256 RGB (depth is ignored), 2048-d feature.
defaults:
  - /schema/encoder_resnet50@_here_
  - _self_

name: resnet50
# Local torchvision-format state dict (e.g. resnet50-0676ba61.pth); null = random init.
# A path resolves by fingan.paths.resolve (working directory, repository, shared data folder).
weights: null
freeze: false            # true = trainable_layers 0 (feature extractor only)
trainable_layers: 5      # trainable stages from the top: layer4, layer3, layer2, layer1, conv1
resolution: 256          # input side in px (images are resized)
mask_background: false   # true: pixels outside the object mask become the mean colour
channels_last: true      # channels-last memory format: faster convs on CPU
