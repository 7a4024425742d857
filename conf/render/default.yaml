# PyBullet TinyRenderer RGB-D views of each object (fingan.render.Renderer.from_config).
# Camera: OpenCV axes (x right, y down, z forward); depth = camera z in metres, background 0.
defaults:
  - /schema/render@_here_
  - _self_

width: 256          # pixels (paper: 256x256)
height: 256
n_views: 100        # viewpoints per object on a sphere around it (paper: 100 per training object)
fov_deg: 45.0       # vertical field of view, degrees
near: 0.01          # clip planes, metres
far: 10.0
distance: null      # camera-to-object distance (m); null = chosen so the object fills `fill`
fill: 0.85          # bounding-sphere silhouette radius as a fraction of half the image (0, 1]
color: [0.75, 0.75, 0.75]   # RGB in [0, 1] for meshes without a texture
light:
  follow_camera: true       # head-light at the camera, so every view is lit
  direction: [1.0, 1.0, 1.0]  # world direction towards the light when follow_camera is false
  color: [1.0, 1.0, 1.0]
  distance: 2.0
  ambient: 0.6
  diffuse: 0.35
  specular: 0.05
  shadow: false
