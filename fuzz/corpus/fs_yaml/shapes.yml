%YAML 1.2
---
K: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1754.1123627841946, 0., 645.384741542759, 0.,
       1752.9027557721547, 529.49022809895587, 0., 0., 1. ]
dist: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.071099999999999997, -0.185, 0.00023000000000000001,
       0.00055000000000000003, 1.8400000000000001 ]
img_shape: !!opencv-matrix
   rows: 2
   cols: 1
   dt: d
   data: [ 1024., 1280. ]
rms: 0.12345678901230001
flags: 14
negative: -3
when: "Fri Jan  3 10:00:00 2025"
rvecs: !!opencv-matrix
   rows: 3
   cols: 1
   dt: "3d"
   data: [ 0.10000000000000001, -0.20000000000000001,
       0.29999999999999999, 0.01, 0.02, -0.029999999999999999, 1.5,
       -1.0000000000000001e-09, 2.0000000000000002e-05 ]
tvecs_f: !!opencv-matrix
   rows: 2
   cols: 1
   dt: "3f"
   data: [ 10., 20., 700., -5.5, 0.25, 650. ]
labels: !!opencv-matrix
   rows: 2
   cols: 3
   dt: i
   data: [ 1, 2, 3, 4, 5, 6 ]
mask: !!opencv-matrix
   rows: 2
   cols: 2
   dt: u
   data: [ 0, 255, 7, 9 ]
volume: !!opencv-nd-matrix
   sizes: [ 2, 2, 2, 2 ]
   dt: d
   data: [ 0., 0.5, 1., 1.5, 2., 2.5, 3., 3.5, 4., 4.5, 5., 5.5, 6., 6.5,
       7., 7.5 ]
numbers:
   - 1
   - 2.5
   - -7
   - a string
views:
   -
      file: "view_0.png"
      rms_px: 0.12
      index: 0
   -
      file: "view 1.png"
      rms_px: 0.25
      index: 1
rvec_list:
   - !!opencv-matrix
      rows: 3
      cols: 1
      dt: d
      data: [ 0.10000000000000001, 0.20000000000000001,
          0.29999999999999999 ]
   - !!opencv-matrix
      rows: 3
      cols: 1
      dt: d
      data: [ -0.10000000000000001, 0., 0.050000000000000003 ]
grid:
   -
      - 1
      - 2
      - 3
   -
      - 4
      - 5
      - 6
flow_seq: [ 1, 2, [ 3, 4.5 ] ]
flow_map: { width:1920, height:1080, label:projector one }
nested:
   camera:
      model: pinhole
      K: !!opencv-matrix
         rows: 3
         cols: 3
         dt: f
         data: [ 2., 0., 0., 0., 2., 0., 0., 0., 2. ]
      size: { w:640, h:480 }
   serial: A-113
