# Training set of a circular_ring detector for a cell that is not quite its
# config: train_circular_ring.yaml (the same seed, so the same piles) with
# each scene's camera, albedos and sensor noise drawn as randomize: below
# says (assets/detectors/README.md, "Randomized scenes").
name: train_circular_ring_randomized
seed: 202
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
dataset:
  labels: visible       # rings the filter may reveal; the filter picks the top layer
  min_visib_fract: 0.75 # at most a quarter hidden by neighbours
  valid_fraction: 0.15  # scenes held out for the AP of each checkpoint
  filter_variants: 2    # depth-filtered copies at the levels the filter meets
randomize:            # per scene, from its seed; the crop and the encoder's range stay the config's
  camera_offset_mm: [20, 20, 30]  # a hand-measured camera mount: +-20 mm across, +-30 mm in height
  camera_tilt_deg: 3
  camera_roll_deg: 5
  object_albedo_frac: 0.3         # the rings' IR albedo x 0.7-1.3: another steel finish
  bin_albedo_frac: 0.3            # the tote's (0.3) likewise
  noise_scale: [0.7, 1.5]         # another unit's noise
