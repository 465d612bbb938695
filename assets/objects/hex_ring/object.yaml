# binpick object model. Made by:
#   binpick model ring --outer-mm 45 --inner-mm 30 --height-mm 5 --sides 6 --out assets/objects/hex_ring
class_name: hex_ring
mesh: hex_ring.ply   # mm, origin at the centre, z along the ring axis
shape:
  type: ring
  outer_mm: 45   # across flats for an n-gon, diameter when round
  inner_mm: 30   # round hole diameter
  height_mm: 5
  sides: 6   # 0 = round
  segments: 72   # angular samples of the mesh
diameter_mm: 52.20153254   # max vertex distance (BOP)
volume_mm3: 5238.699632
bbox_min_mm: [-25.98076211, -22.5, -2.5]
bbox_size_mm: [51.96152423, 45, 5]
# BOP models_info form: 4x4 row-major, translation in mm; identity excluded.
symmetries_discrete:
  - [0.5, -0.8660254038, 0, 0, 0.8660254038, 0.5, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
  - [-0.5, -0.8660254038, 0, 0, 0.8660254038, -0.5, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
  - [-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
  - [-0.5, 0.8660254038, 0, 0, -0.8660254038, -0.5, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
  - [0.5, 0.8660254038, 0, 0, -0.8660254038, 0.5, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
  - [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
  - [0.5, 0.8660254038, 0, 0, 0.8660254038, -0.5, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
  - [-0.5, 0.8660254038, 0, 0, 0.8660254038, 0.5, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
  - [-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
  - [-0.5, -0.8660254038, 0, 0, -0.8660254038, 0.5, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
  - [0.5, -0.8660254038, 0, 0, -0.8660254038, -0.5, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
symmetries_continuous:
  []
material:
  ir_albedo: 0.55   # diffuse reflectance at 850 nm, [0, 1]
physics:
  density_g_cm3: 7.85
  mass_g: 41.12379211   # density * volume
  friction: 0.5
  restitution: 0.1
  collision: ring_sectors   # ring_sectors | hacd | convex_hull
  collision_pieces: 12
