# The paper's hexagonal-ring experiment (paper_hex.yaml) in a cell that is
# not quite its config: each pile is seen from its own camera, moved and
# turned as far as a hand-measured mount may be, with its own albedos and
# sensor noise (the `randomize:` section below, the same as
# assets/detectors/test_hex_ring_randomized.yaml's). The crop stays this
# config's; the encoder's range follows the floor each frame shows
# (encode: follow_floor), and a pick that takes nothing out is not made
# at its spot again (bench: skip_failed_spots). README, "A cell that is
# not quite its config"; results/randomized_cell.
name: paper_hex_randomized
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
  # The working area shifts by how much deeper each frame shows the bin
  # floor than this config's camera would (README, "The working area that
  # follows the floor"): a camera 20 mm higher than measured no longer hides
  # the rings on the floor from every level of the depth filter.
  follow_floor: true
bench:
  # The paper's experiment (4.1): 5 piles, each picked until nothing is detected.
  tests: 5
  detector: yolo:../detectors/hex_ring_randomized   # the hex model fine-tuned on randomized piles (assets/detectors/README.md)
  mask_iou_min: 0.5    # TP: the projected model matches the object's visible mask
  mssd_max_frac: 0.1   # ... and MSSD <= 0.1 x diameter (symmetry-aware)
  # A pick that takes nothing out (a box on a tote brighter than Eq. 2's
  # threshold) is not made at its spot again, as a cell whose gripper
  # reports an empty grasp does (the paper's loop picks it again).
  skip_failed_spots: true
randomize:                        # per pile, from its seed
  camera_offset_mm: [20, 20, 30]  # +-20 mm across, +-30 mm in height
  camera_tilt_deg: 3
  camera_roll_deg: 5
  object_albedo_frac: 0.3         # the rings' IR albedo (0.55) x 0.7-1.3
  bin_albedo_frac: 0.3            # the tote's (0.3) likewise
  noise_scale: [0.7, 1.5]         # another unit's noise
