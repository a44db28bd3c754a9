"""Rig trajectories, the IMU model and the sensor files of a sequence (plain numpy/scipy, no Blender).

Import the submodules directly: trajectory (make_trajectory, camera_poses, default_T_cam0_imu),
imu (imu_grade, imu_config_from_mapping, simulate_imu), streams (write_sensor_streams,
frame_timestamps_ns) and euroc (export_euroc).
"""
