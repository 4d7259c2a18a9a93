%YAML:1.0
---
image_width: 800
image_height: 600
camera_name: "A"
distortion_model: "radtan"
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 664.958840331592, 0.0, 392.56173236258593, 0.0, 663.4376639329828, 300.6070111683238, 0.0, 0.0, 1.0 ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -0.0668221810265921, 0.02, 0.0, 0.0, 0.0 ]
