palletpose:
  ros__parameters:
    input: depth
    depth_topic: depth/image_rect_raw
    camera_info_topic: depth/camera_info
    cloud_topic: points
    cloud_up: optical
    depth_scale: 0.001
    base_frame: base_link
    use_tf: true
    tf_timeout_s: 0.05
    sync_slop_s: 0.05
    sync_queue: 10
    publish_tf: true
    pallet_frame_prefix: pallet_
    pose_min_score: 0.0
    detections_topic: ~/detections
    pose_topic: ~/pose
    markers_topic: ~/markers
    diagnostics_topic: /diagnostics
    warmup: true
    detector:
      points:
        depth_min_m: 0.3
        depth_max_m: 6.0
        detect_stride: 2
        mm_guard_m: 50.0
      floor:
        mode: auto
        max_tilt_deg: 45.0
        lower_fraction: 0.6
        inlier_m: 0.02
        inlier_quadratic: 0.004
        iterations: 64
        min_inliers: 200
        sample_points: 3000
        seed: 0
        track: true
        track_max_step_deg: 3.0
        track_max_step_m: 0.05
        track_hold_frames: 15
      band:
        min_m: 0.01
        max_m: 0.2
        reference_heights_m:
        - 0.0
        noise_margin_sigma: 3.0
      cluster:
        voxel_m: 0.02
        tolerance_m: 0.04
        min_voxels: 8
        max_voxels: 20000
        min_extent_m: 0.25
      outliers:
        enabled: true
        neighbours: 8
        std_ratio: 2.5
      face:
        max_angle_deg: 45.0
        inlier_m: 0.02
        inlier_quadratic: 0.00417
        inlier_max_m: 0.08
        iterations: 96
        min_inliers: 12
        max_planes: 3
        seed: 1
      template:
        types:
        - epal
        - iso_1200x1000
        - half_800x600
        - gma_block
        - gma_stringer
        catalogue_file: ''
        generic: true
        cell_m: 0.01
        min_score: 0.8
        min_coverage: 0.35
        min_pocket_open: 0.6
        min_column_solid: 0.6
        solid_min_m: 0.005
        solid_sigma: 3.0
        missing_through_weight: 0.3
        ignore_below_m: 0.025
        pixels_per_cell: 2.0
      width_gate:
        tolerance_m: 0.1
      pose:
        max_yaw_disagreement_deg: 5.0
        iterations: 3
        refine_lateral: true
        min_column_support: 0.6
        min_pocket_opening: 0.5
      max_detections: 20
