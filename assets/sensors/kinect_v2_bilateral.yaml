# Kinect v2 (time-of-flight) sensor profile with libfreenect2's joint bilateral
# filter, which kinect_v2.yaml leaves out. The filter averages each pixel's
# phasors over 3x3, so the noise before it is set higher than kinect_v2.yaml's
# output figures, until `binpick noise` gives the same output as kinect_v2.yaml
# (assets/experiments/lateral_plate.yaml with this sensor, 30 frames, README
# "libfreenect2's bilateral filter"): flat depth sd 1.185 against 1.186 mm
# (axial and amplitude noise x 3.0: the filter leaves 0.334 of it) and a
# straight edge's pixel spread 1.179 against 1.184 px (lateral sigma 3.0 px:
# the filter blends the edge). What it changes: neighbouring pixels' noise is
# 0.64 correlated (0.00 without the filter), as a real unit's would be.
# Units: mm, px, degrees.
# Every effect has `enabled` and `scale`; with every effect disabled the depth
# is the exact Z of each pixel's centre ray.
camera:
  # libfreenect2 factory depth intrinsics of a typical unit (TOOLCHAIN.md;
  # libfreenect2 Freenect2Device::IrCameraParams). Brown model as OpenCV.
  width: 512
  height: 424
  fx: 365.456
  fy: 365.456
  cx: 254.878
  cy: 205.395
  k1: 0.0905474
  k2: -0.26819
  k3: 0.0950862
  p1: 0
  p2: 0
samples_per_pixel: 4          # S sub-pixel rays (R2 sequence, the first at the centre)
# IR of an albedo-1 surface at 1 m, normal incidence, in libfreenect2 IR units
# ([0, 65535], raw amplitude x ab_output_multiplier 16). Assumed: puts matte
# steel at 0.7 m near 20000, inside the range Kinect v2 users report.
ir_at_1m: 20000
modulation_mhz: [80, 16, 120]  # Kinect v2 modulation frequencies (TOOLCHAIN.md; Sell & O'Connor, IEEE Micro 2014)
ir_shot_noise:                 # Poisson photon noise on the raw amplitude: sigma_IR = sqrt(gain * IR)
  enabled: true
  scale: 1
  gain: 16                     # libfreenect2 ab_output_multiplier
axial_noise:                   # Fankhauser et al. 2015, sigma_z = 1.5 - 0.5 z + 0.3 z^2 + 0.1 z^1.5 theta^2 / (pi/2 - theta)^2 (z in m)
  enabled: true
  scale: 3.0                   # before the filter, which leaves 0.334 of it on a plane
amplitude_noise:               # phase noise ~ 1/sqrt(amplitude) (Lange 2000; Frank et al. 2009), floor ~1.2 mm
  enabled: true
  scale: 3.0                   # before the filter, as axial_noise
  k_mm: 53.7                   # sigma = k / sqrt(IR): reaches the floor at IR = 2000
  floor_mm: 1.2
lateral_noise:                 # edge jitter, ~1.6 px (Fankhauser et al. 2015 via TOOLCHAIN.md)
  enabled: true
  scale: 1
  sigma_px: 3.0                # before the filter: its output spreads an edge as kinect_v2.yaml's 1.6 px
mixed_pixels:                  # amplitude-weighted phasor sum of the S sub-samples per frequency
  enabled: true
  scale: 1
multipath:                     # one diffuse bounce per pixel (cosine-weighted secondary rays)
  enabled: true
  scale: 1
  rays: 1                      # bounce rays per pixel, each 1/rays of the estimate
  static: false                # true: the same rays in every frame (a still bin's multipath does not change)
low_amplitude:                 # libfreenect2 DepthPacketProcessor::Parameters ab_threshold
  enabled: true
  scale: 1
  ab_threshold: 10
range_limits:                  # Kinect v2 valid depth 500-4500 mm (libfreenect2 min_depth / max_depth)
  enabled: true
  scale: 1
  min_mm: 500
  max_mm: 4500
bilateral_filter:              # libfreenect2 joint bilateral filter on the phasors (filterPixelStage1), on as
  enabled: true                # in libfreenect2
  scale: 1                     # x exp (0: a plain 3x3 kernel)
  exp: 5                       # libfreenect2 joint_bilateral_exp
  ab_threshold: 3              # joint_bilateral_ab_threshold (raw amplitude, IR / 16)
  max_edge: 2.5                # joint_bilateral_max_edge: a pixel whose summed phase distance reaches it is dropped
flying_pixel_filter:           # libfreenect2 edge-aware filter (filterPixelStage2), on by default as in libfreenect2
  enabled: true
  scale: 1
  edge_ab_avg_min_value: 50
  edge_ab_std_dev_threshold: 0.05
  edge_close_delta_mm: 50
  edge_far_delta_mm: 30
  edge_max_delta_mm: 100
  edge_avg_delta_mm: 0
quantization:                  # Kinect SDK depth is whole millimetres (uint16 mm)
  enabled: true
  scale: 1
  step_mm: 1
depth_offset:                  # static bias; 0 until measured on a real unit (none is cited here)
  enabled: true
  scale: 1
  offset_mm: 0
