# Test set of the hex_ring detector (assets/detectors/README.md): the training
# config (train_hex_ring.yaml) with its own seed, every pile held out. Neither
# training nor the choice of checkpoint sees it.
name: test_hex_ring
seed: 303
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
dataset:
  labels: visible       # rings the filter may reveal; the filter picks the top layer
  min_visib_fract: 0.75 # at most a quarter hidden by neighbours
  valid_fraction: 1.0   # every scene held out: a test set, never trained on or used to pick a checkpoint
  filter_variants: 2    # depth-filtered copies at the levels the filter meets
