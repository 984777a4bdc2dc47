# dvgt2_node on the 6 nuScenes cameras, as written by `nuscenes_to_bag` (view order = DVGT's
# nuScenes order). Images are 1600x900 (-> 512x288 model input), rectified, JPEG.
#   ros2 run dvgt2_ros dvgt2_node --ros-args --params-file config/nuscenes.yaml \
#       -p checkpoint:=/path/dvgt2.pt
dvgt2:
  ros__parameters:
    camera_topics:
      - /cam_front/image_rect/compressed
      - /cam_front_right/image_rect/compressed
      - /cam_front_left/image_rect/compressed
      - /cam_back/image_rect/compressed
      - /cam_back_right/image_rect/compressed
      - /cam_back_left/image_rect/compressed
    checkpoint: ''
    preset: dvgt2
    device: auto
    dtype: auto
    window: 4
    # nuScenes key-frame cameras fire as the lidar sweeps past them: tens of ms apart
    sync_slop: 0.1
    model_rate_hz: 2.0
    base_frame: base_link
    odom_frame: odom
    points_stride: 4
    points_min_conf: 1.0
    points_max_range: 80.0
    noise: zero
    seed: 0
    # ego status is used only by checkpoints fine-tuned with it; DVGT's nuScenes data uses the
    # (right, left, straight, unknown) command order
    odometry_topic: /ego/odom
    acceleration_topic: /ego/accel
    command_topic: /ego/command
    command_order: nuscenes
