# The paper's hexagonal-ring experiment (section 4.1, Table 2): 30 rings
# (45 mm across flats, 30 mm hole, 5 mm high) randomly piled in a box.
# Paths are relative to this file. Units: mm, s, degrees.
name: paper_hex
seed: 1
bin:
  # The paper gives no box size; this one holds a 30-ring pile one to two
  # rings deep, as in its Fig. 4 and 11.
  inner_size_mm: [260, 200]
  wall_height_mm: 100
  wall_thickness_mm: 10
  floor_thickness_mm: 10
  friction: 0.5
  restitution: 0.1
objects:
  - model: ../objects/hex_ring
    count: 30
physics:
  substep_hz: 480
  wave_size: 10
encode:
  # Eq. 2: the bin is the background. Its floor returns about 12600 (albedo
  # 0.3 at 690 mm), a ring's top face about 23400 (albedo 0.55), so this
  # threshold removes the bin and keeps ring faces tilted up to ~50 degrees.
  ir_threshold: 14000
bench:
  # The paper's experiment (4.1): 5 piles, each picked until nothing is detected.
  tests: 5
  detector: yolo:../detectors/hex_ring   # binpick's shipped model (assets/detectors/README.md)
  mask_iou_min: 0.5    # TP: the projected model matches the object's visible mask
  mssd_max_frac: 0.1   # ... and MSSD <= 0.1 x diameter (symmetry-aware)
