<?xml version="1.0"?>
<opencv_storage>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1142.7558829107468 0.0 -83.78463534167815 0.0
    1125.2925120346843 -2.226220204351381 0.0 0.0
    1.0</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    0.21213123588986388 -0.19178811898253242 -0.02290692155467738 -0.04188377287535324
    0.0</data></distortion_coefficients>
<image_width>320</image_width>
<image_height>240</image_height>
<avg_reprojection_error>0.1353168451102121</avg_reprojection_error>
</opencv_storage>
