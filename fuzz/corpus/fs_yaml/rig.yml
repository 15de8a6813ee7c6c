%YAML:1.0
---
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 450.0, 0.0, 159.5, 0.0,
        450.0, 127.5, 0.0, 0.0,
        1.0 ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.05, 0.0, 0.0002, -0.0001,
        0.0 ]
S: !!opencv-matrix
   rows: 2
   cols: 1
   dt: d
   data: [ 320.0, 256.0 ]
M4: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 337.5, 0.0, 127.5, 0.0,
        337.5, 95.5, 0.0, 0.0,
        1.0 ]
D4: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.0, 0.0, 0.0, 0.0,
        0.0 ]
S4: !!opencv-matrix
   rows: 2
   cols: 1
   dt: d
   data: [ 256.0, 192.0 ]
Rlp: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0.973417168333576, -0.0, 0.2290393337255473, 0.0,
        1.0000000000000002, 0.0, -0.2290393337255473, 0.0,
        0.973417168333576 ]
Tlp: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -175.2150903000437, -0.0, 41.22708007059851 ]
