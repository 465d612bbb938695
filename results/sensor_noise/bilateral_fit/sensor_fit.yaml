# binpick sensor profile, fitted by:
#   binpick noise --source sim:assets/experiments/lateral_plate.yaml --sensor assets/sensors/kinect_v2_bilateral.yaml --frames 10 --edge-roi 232,212,268,238 --fit assets/experiments/lateral_plate.yaml --out results/sensor_noise/bilateral_fit
# to sim:assets/experiments/lateral_plate.yaml: edge spread 1.137 px, flat temporal std 1.160 mm (noise.md). The rest is assets/experiments/lateral_plate.yaml's profile.
# warning: neighbouring flat pixels' noise is correlated 0.64 in the recording and -0.00 in the simulator: the profile draws another kind of noise (for a filtered one, assets/sensors/kinect_v2_bilateral.yaml as the config's sensor)
camera:
  width: 512
  height: 424
  fx: 365.456
  fy: 365.456
  cx: 254.878
  cy: 205.395
  k1: 0.0905474
  k2: -0.26819
  k3: 0.0950862
  p1: 0.0
  p2: 0.0
samples_per_pixel: 4
ir_at_1m: 20000.0
modulation_mhz: [80.0,16.0,120.0]
ir_shot_noise:
  enabled: true
  scale: 1.0
  gain: 16.0
axial_noise:
  enabled: true
  scale: 0.9938270088231194
amplitude_noise:
  enabled: true
  scale: 0.9938270088231194
  k_mm: 53.7
  floor_mm: 1.2
lateral_noise:
  enabled: true
  scale: 1.0
  sigma_px: 1.524560879852043
mixed_pixels:
  enabled: true
  scale: 1.0
multipath:
  enabled: true
  scale: 1.0
  rays: 1
  static: false
low_amplitude:
  enabled: true
  scale: 1.0
  ab_threshold: 10.0
range_limits:
  enabled: true
  scale: 1.0
  min_mm: 500.0
  max_mm: 4500.0
bilateral_filter:
  enabled: false
  scale: 1.0
  exp: 5.0
  ab_threshold: 3.0
  max_edge: 2.5
flying_pixel_filter:
  enabled: true
  scale: 1.0
  edge_ab_avg_min_value: 50.0
  edge_ab_std_dev_threshold: 0.05
  edge_close_delta_mm: 50.0
  edge_far_delta_mm: 30.0
  edge_max_delta_mm: 100.0
  edge_avg_delta_mm: 0.0
quantization:
  enabled: true
  scale: 1.0
  step_mm: 1.0
depth_offset:
  enabled: true
  scale: 1.0
  offset_mm: 0.0
