# Simulated by markercl simulate; see docs/simulator.md
name: markercl simulation, seed 2026
description: '30 simulated frame pairs (static motion, rig A static); rig A''s images (a/) show rig B''s
  LEDs and vice versa. Truth: groundtruth.csv, truth_centroids.csv, mocap_truth.yaml.'
rigs:
  A:
    camera: ../../calib/cam_a.yaml
    images: a
    markers:
      L: [-0.4155, 0.0, 0.0]
      R: [0.4155, 0.0, 0.0]
    timestamps: timestamps_a.csv
    mocap_body: RigA
  B:
    camera: ../../calib/cam_b.yaml
    images: b
    markers:
      L: [-0.3785, 0.0, 0.0]
      R: [0.3785, 0.0, 0.0]
    timestamps: timestamps_b.csv
    mocap_body: RigB
groundtruth: groundtruth.csv
mocap: mocap.csv
simulation:
  generator: markercl 0.1.0
  seed: 2026
  truth_centroids: truth_centroids.csv
  image_extension: .png
  frame_rate: 1.0
  options:
    frames: 30
    seed: 2026
    width: 800
    height: 600
    fov_deg: 75.0
    distortion: [-0.08, 0.02, 0.0, 0.0, 0.0]
    camera_spread: 1.0
    calib_a: null
    calib_b: null
    calib_format: opencv
    baseline_a: 0.831
    baseline_b: 0.757
    offset_a: 0.0
    offset_a_dir: 0.0
    offset_b: 0.0
    offset_b_dir: 0.0
    distance: [3.5, 6.5]
    height_b: [1.0, 2.0]
    height_a: [0.9, 1.2]
    yaw: [-20.0, 20.0]
    pitch: [-12.0, 12.0]
    roll: [-20.0, 20.0]
    margin_px: 20.0
    motion: static
    fps: null
    motion_period: 2.0
    a_moving: false
    led_brightness: 0.7
    led_blur_px: 1.0
    led_size: 0.003
    led_viewing_angle: 140.0
    led_colors: [white, white, white, white]
    color: null
    bit_depth: 8
    image_format: png
    background: 0.01
    read_noise: 1.5
    full_well: 4000.0
    black_level: 2.0
    hot_pixels: 10
    bloom: 0.0
    distractors: [0, 1]
    distractor_kinds: [reflection, blob]
    drop_prob: 0.0
    mocap: true
    mocap_rate: 120.0
    mocap_noise: 0.0002
    mocap_noise_deg: 0.05
    mocap_dropout: 0.002
    mocap_time_offset: 0.0
    mocap_version: '1.23'
    mocap_units: Meters
  mocap_truth: mocap_truth.yaml
