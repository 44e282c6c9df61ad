# PMD CamCube 3.0 intrinsics of the thesis, section 4.1 (config intrinsics)
# tofnav camera intrinsics (ROS camera_info layout)
image_width: 204
image_height: 204
camera_name: camcube
camera_matrix:
  rows: 3
  cols: 3
  data: [280.359, 0.0, 94.8891, 0.0, 282.251, 115.451, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.428663, 0.221012, -0.000661, 0.000732, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [280.359, 0.0, 94.8891, 0.0, 0.0, 282.251, 115.451, 0.0, 0.0, 0.0, 1.0, 0.0]
