# The paper's circular-ring experiment (section 4.1, Table 3): 20 rings
# (70 mm outer, 55 mm hole, 10 mm high) randomly piled in a box.
# Paths are relative to this file. Units: mm, s, degrees.
name: paper_circular
seed: 1
bin:
  # The paper gives no box size; this one holds a 20-ring pile one to two
  # rings deep, as in its Fig. 4 and 11.
  inner_size_mm: [260, 200]
  wall_height_mm: 100
  wall_thickness_mm: 10
  floor_thickness_mm: 10
  friction: 0.5
  restitution: 0.1
objects:
  - model: ../objects/circular_ring
    count: 20
physics:
  substep_hz: 480
  wave_size: 10
encode:
  # Eq. 2: the bin is the background. Its floor returns about 12600 (albedo
  # 0.3 at 690 mm), a ring's top face about 23400 (albedo 0.55), so this
  # threshold removes the bin and keeps ring faces tilted up to ~50 degrees.
  ir_threshold: 14000
pipeline:
  # A round ring leaning from below the depth filter's level onto the top
  # layer shows only its upper part there, and the detector misses it; the
  # ring it leans on is then picked, not topmost. relook: one detector run
  # on the unfiltered image too (pipeline/verify/verify.hpp, VerifyParams::
  # relook). Held-out seeds 9-16: 749 -> 758 TP; 18-21: 374 -> 378. The hex
  # ring loses with it (1052 -> 1027), so paper_hex leaves it off.
  relook: true
bench:
  # The paper's experiment (4.1): 5 piles, each picked until nothing is detected.
  tests: 5
  detector: yolo:../detectors/circular_ring   # binpick's shipped model (assets/detectors/README.md)
  mask_iou_min: 0.5    # TP: the projected model matches the object's visible mask
  mssd_max_frac: 0.1   # ... and MSSD <= 0.1 x diameter (symmetry-aware)
