%YAML:1.0
---
image_width: 800
image_height: 600
camera_name: "B"
distortion_model: "radtan"
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 683.2059271066374, 0.0, 401.41341500158154, 0.0, 681.7270747129829, 300.8177573430287, 0.0, 0.0, 1.0 ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -0.0811318902712945, 0.02, 0.0, 0.0, 0.0 ]
