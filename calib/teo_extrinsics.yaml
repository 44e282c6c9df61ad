# Teo: front_laser -> camera of the thesis, section 4.1 (config frames.tf_chain)
# tofnav extrinsics: the transform parent_frame -> child_frame
parent_frame: front_laser
child_frame: camera
translation: [0.13, 0.0, 0.0]
rotation_rpy: [-2.09, 0.0, -1.5707]
rotation_quaternion: [0.6116234617369367, -0.6115645488465835, 0.3548811620764068, -0.35491534828786936]
source: thesis section 4.1 (config frames.tf_chain)
