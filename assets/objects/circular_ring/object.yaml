# binpick object model. Made by:
#   binpick model ring --outer-mm 70 --inner-mm 55 --height-mm 10 --sides 0 --out assets/objects/circular_ring
class_name: circular_ring
mesh: circular_ring.ply   # mm, origin at the centre, z along the ring axis
shape:
  type: ring
  outer_mm: 70   # across flats for an n-gon, diameter when round
  inner_mm: 55   # round hole diameter
  height_mm: 10
  sides: 0   # 0 = round
  segments: 96   # angular samples of the mesh
diameter_mm: 70.71067812   # max vertex distance (BOP)
volume_mm3: 14715.70408
bbox_min_mm: [-35, -35, -5]
bbox_size_mm: [70, 70, 10]
# BOP models_info form: 4x4 row-major, translation in mm; identity excluded.
symmetries_discrete:
  - [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
symmetries_continuous:
  - {axis: [0, 0, 1], offset: [0, 0, 0]}
material:
  ir_albedo: 0.55   # diffuse reflectance at 850 nm, [0, 1]
physics:
  density_g_cm3: 7.85
  mass_g: 115.518277   # density * volume
  friction: 0.5
  restitution: 0.1
  collision: ring_sectors   # ring_sectors | hacd | convex_hull
  collision_pieces: 16
