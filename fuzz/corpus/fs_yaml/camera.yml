%YAML:1.0
---
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1142.7558829107468, 0.0, -83.78463534167815, 0.0,
        1125.2925120346843, -2.226220204351381, 0.0, 0.0,
        1.0 ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.21213123588986388, -0.19178811898253242, -0.02290692155467738, -0.04188377287535324,
        0.0 ]
image_width: 320
image_height: 240
avg_reprojection_error: 0.1353168451102121
