%YAML 1.2
---
image_width: 320
image_height: 240
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 300., 0., 159.5, 0., 300., 119.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.12, 0.029999999999999999, 0.00080000000000000004,
       -0.00050000000000000001, 0. ]
rotation: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0., 1., 0., 0.060495060401890344, 0., -0.99816849663119089,
       -0.99816849663119089, 0., -0.060495060401890344 ]
translation: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 0., 0.94826007179963134, 3.3635253583451039 ]
