# dvgt2_node on the 8 OpenScene / NAVSIM cameras, as written by `openscene_to_bag` (view order =
# DVGT's OpenScene order). Images are 1920x1080 (-> 512x288), distorted, JPEG, all 8 share the
# frame stamp, 2 Hz.
#   ros2 run dvgt2_ros dvgt2_node --ros-args --params-file config/openscene.yaml \
#       -p checkpoint:=/path/dvgt2.pt
dvgt2:
  ros__parameters:
    camera_topics:
      - /cam_f0/image_raw/compressed
      - /cam_b0/image_raw/compressed
      - /cam_l0/image_raw/compressed
      - /cam_l1/image_raw/compressed
      - /cam_l2/image_raw/compressed
      - /cam_r0/image_raw/compressed
      - /cam_r1/image_raw/compressed
      - /cam_r2/image_raw/compressed
    checkpoint: ''
    preset: dvgt2
    device: auto
    dtype: auto
    window: 4
    sync_slop: 0.05
    model_rate_hz: 2.0
    base_frame: base_link
    odom_frame: odom
    points_stride: 4
    points_min_conf: 1.0
    points_max_range: 80.0
    noise: zero
    seed: 0
    odometry_topic: /ego/odom
    acceleration_topic: /ego/accel
    command_topic: /ego/command
    command_order: navsim
